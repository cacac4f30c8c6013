"""Primitives for the executor: loaded from a folder, or taught by the simulated teacher and cached.

The teacher (perception.sim.teacher) is given the catalogue's real contact heights, so that the
learned motions end where the parts are. Trained primitives are cached in the user cache folder
(platformdirs), keyed by a hash of everything they depend on; a miss retrains, never downloads.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import platformdirs

from domains.catalogue import Catalogue
from domains.errors import ExecutionError
from executor.grounding import SKILL_ACTIONS
from executor.sim.contacts import part_extent_of
from learning.primitives import Primitive
from perception.sim.teacher import TeachGeometry, teach

CACHE_VERSION = 1


def teach_geometry(catalogue: Catalogue) -> TeachGeometry:
    """Contact heights of the teacher's motions, measured on the catalogue's parts (m, part frames)."""
    bolt, screw, nut, board = (catalogue.get(i) for i in ("bolt", "screw", "nut", "baseboard"))
    _, bolt_top, _ = part_extent_of(bolt)
    head = max(bolt.solids, key=lambda p: p.T[2, 3])
    _, screw_top, _ = part_extent_of(screw)
    slot_bottom = min((h.T[2, 3] - h.half_size[-1] for h in screw.holes), default=screw_top)
    _, nut_top, _ = part_extent_of(nut)
    _, board_top, _ = part_extent_of(board)
    lo, hi = board.bounds()
    return TeachGeometry(
        bolt_head_top=bolt_top,
        bolt_head_height=2 * float(head.half_size[-1]),
        screw_head_top=screw_top,
        screw_slot_depth=max(screw_top - slot_bottom, 0.0),
        screw_advance=float(screw.thread_pitch or 0.0) / 2.0,
        nut_height=nut_top,
        board_top=board_top,
        board_edge_x=float(hi[0]),
    )


def train(
    catalogue: Catalogue, actions: Iterable[str] = SKILL_ACTIONS, *, n_demos: int = 8, seed: int = 0
) -> dict[str, Primitive]:
    """Fit one primitive per action on the simulated teacher's demonstrations (paper §5: 40 steps, 3 Gaussians)."""
    geometry = teach_geometry(catalogue)
    out = {}
    for k, action in enumerate(actions):
        demos = teach(action, n_demos=n_demos, seed=seed + 7919 * k, geometry=geometry)
        prim = Primitive.fit(demos, n_components=3, n_steps=40)
        out[action] = prim
    return out


def cache_dir() -> Path:
    """The user cache folder of trained primitives."""
    return Path(platformdirs.user_cache_dir("pad")) / "primitives"


def _key(catalogue: Catalogue, actions: tuple[str, ...], n_demos: int, seed: int) -> str:
    g = teach_geometry(catalogue)
    # the teacher's and the learner's code are part of the key: a change there retrains
    import learning.primitives as lp
    import perception.sim.teacher as pt

    code = hashlib.sha256(
        Path(pt.__file__).read_bytes() + Path(lp.__file__).read_bytes()
    ).hexdigest()
    blob = json.dumps(
        {
            "v": CACHE_VERSION,
            "g": [float(x) for x in vars(g).values()],
            "a": actions,
            "n": n_demos,
            "code": code,
            "s": seed,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def cached(
    catalogue: Catalogue,
    actions: Iterable[str] = SKILL_ACTIONS,
    *,
    n_demos: int = 8,
    seed: int = 0,
    root: Path | None = None,
) -> dict[str, Primitive]:
    """The teacher's primitives from the cache, trained and stored there on a miss."""
    acts = tuple(actions)
    folder = (root or cache_dir()) / _key(catalogue, acts, n_demos, seed)
    try:
        return load(folder, acts)
    except (ExecutionError, OSError, ValueError):
        pass
    prims = train(catalogue, acts, n_demos=n_demos, seed=seed)
    # written beside and renamed into place: parallel trials never read a half-written folder
    tmp = folder.with_name(f"{folder.name}.tmp-{os.getpid()}")
    try:
        for a, p in prims.items():
            p.save(tmp / a)
        os.rename(tmp, folder)
    except OSError:
        pass  # another process won the race, or a read-only cache: the primitives are in memory
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return prims


def load(directory: str | Path, actions: Iterable[str] | None = None) -> dict[str, Primitive]:
    """Primitives saved as ``DIR/<action>/`` (Primitive.save); only ``actions`` when given."""
    root = Path(directory)
    if not root.is_dir():
        raise ExecutionError(f"{root}: no such primitives folder")
    want = (
        tuple(actions)
        if actions is not None
        else tuple(p.name for p in sorted(root.iterdir()) if p.is_dir())
    )
    out = {}
    for a in want:
        if (root / a).is_dir():
            out[a] = Primitive.load(root / a)
    if actions is not None and set(out) != set(want):
        missing = sorted(set(want) - set(out))
        raise ExecutionError(f"{root}: no primitive for {', '.join(missing)}")
    return out


def primitives_summary(prims: Mapping[str, Primitive]) -> dict[str, dict[str, float]]:
    """Per action: number of demos and mean duration (s), for reports."""
    return {
        a: {"demos": int(p.n_demos), "duration_s": float(np.round(p.duration, 3))}
        for a, p in prims.items()
    }
