"""Object evidence (ψp, ψt) for the Bayesian action model, behind one provider interface.

A provider answers "what did the recogniser decide for a scan of this object?" and "how does
the recogniser err?" (its confusion matrix, measured on calibration scans whose seeds are
disjoint from the evaluation's). Two providers:

- `RecognizerEvidence`: runs a `perception.recognition.Recognizer` on a scan made by a given
  scan function (the simulated rig) and caches each outcome per (object, scan seed), so a
  1800-trial evaluation recognises each scan once.
- `ConfusionEvidence`: draws decisions from a confusion matrix measured elsewhere (used when the
  recogniser cannot be run; reports must say so).

Ground truth enters only as the object that is physically scanned, never as the decision.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from domains.errors import InputError
from domains.files import write_atomic
from learning.actions.bayes import NO_TOOL, UNKNOWN, Confusion

KINDS = ("part", "tool")
#: A scan with at least this many points holds an object: nothing recognised in it is UNKNOWN
#: ("something I do not know"), not "nothing there".
MIN_OBJECT_POINTS = 30


class EvidenceProvider(Protocol):
    """Where ψp and ψt come from."""

    name: str

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """The recogniser's decision for one scan (seed) of `object_id` (None: nothing shown)."""
        ...

    def confusion(self, kind: str) -> Confusion:
        """The recogniser's confusion counts for `kind` ("part" or "tool")."""
        ...


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise InputError(f"unknown evidence kind '{kind}'; known: {', '.join(KINDS)}")


class ConfusionEvidence:
    """Decisions drawn from the rows of measured confusion matrices."""

    def __init__(self, part: Confusion, tool: Confusion, *, name: str = "confusion-matrix") -> None:
        self._conf = {"part": part, "tool": tool}
        self.name = name

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """Sample a decision from the true object's row (seeded)."""
        _check_kind(kind)
        conf = self._conf[kind]
        key = NO_TOOL if object_id is None else object_id
        if key not in conf.labels:
            raise InputError(f"unknown {kind} '{key}'; known: {', '.join(conf.labels)}")
        row = conf.matrix[conf.labels.index(key)]
        if row.sum() <= 0:
            raise InputError(f"no confusion counts for {kind} '{key}'")
        rng = np.random.default_rng([int(seed), 31, conf.labels.index(key)])
        dec = conf.labels[int(rng.choice(len(row), p=row / row.sum()))]
        return None if dec == NO_TOOL else dec

    def confusion(self, kind: str) -> Confusion:
        """The matrix decisions are drawn from."""
        _check_kind(kind)
        return self._conf[kind]


ScanFn = Callable[[str, int], Any]  # (object id, seed) -> scene cloud


class RecognizerEvidence:
    """Runs a recogniser on simulated scans; outcomes cached per (object, seed)."""

    def __init__(
        self,
        recognizer: Any | Callable[[str], Any],
        scan: ScanFn,
        *,
        parts: Sequence[str],
        tools: Sequence[str],
        calibration_seeds: Sequence[int] = tuple(range(10_000, 10_020)),
        cache_file: str | os.PathLike[str] | None = None,
        name: str = "recognizer",
    ) -> None:
        # A recogniser, or a factory kind -> recogniser called only on a cache miss (templates
        # are expensive to build and a full cache needs none).
        self._recognizer = recognizer
        self._built: dict[str, Any] = {}
        self.scan = scan
        self.parts = tuple(parts)
        self.tools = tuple(tools)
        self.calibration_seeds = tuple(calibration_seeds)
        self.name = name
        self._cache_file = Path(cache_file) if cache_file is not None else None
        self._cache: dict[str, str | None] = {}
        #: "points/<kind>/<object>/<seed>" -> points in that scan (kept in the same file).
        self._points: dict[str, int] = {}
        if self._cache_file is not None and self._cache_file.is_file():
            try:
                data = json.loads(self._cache_file.read_text(encoding="utf-8"))
                for k, v in data.items():
                    if str(k).startswith("points/"):
                        self._points[str(k)] = int(v)
                    else:
                        self._cache[str(k)] = None if v is None else str(v)
            except (json.JSONDecodeError, AttributeError, TypeError, ValueError):
                self._cache, self._points = {}, {}  # a damaged cache is rebuilt, never trusted
        self._confusions: dict[str, Confusion] = {}

    def _persist(self) -> None:
        """Merge our outcomes into the cache file (other processes may be filling it too)."""
        if self._cache_file is None:
            return
        merged: dict[str, Any] = {}
        if self._cache_file.is_file():
            try:
                merged = dict(json.loads(self._cache_file.read_text(encoding="utf-8")))
            except (json.JSONDecodeError, TypeError, ValueError):
                merged = {}
        merged.update(self._cache)
        merged.update(self._points)
        write_atomic(self._cache_file, json.dumps(merged, sort_keys=True, indent=0))

    def recognizer(self, kind: str) -> Any:
        """The recogniser used for `kind` (built on first use when given a factory)."""
        if hasattr(self._recognizer, "find"):
            return self._recognizer
        if kind not in self._built:
            self._built[kind] = self._recognizer(kind)
        return self._built[kind]

    def cached(self, object_id: str, kind: str, seed: int) -> bool:
        """Whether the outcome of this scan is already known."""
        return f"{kind}/{object_id}/{int(seed)}" in self._cache

    def _vocab(self, kind: str) -> tuple[str, ...]:
        return self.parts if kind == "part" else self.tools

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """Best detection of the kind's objects in a scan of `object_id`.

        None when there was nothing to scan (or the scan is empty); UNKNOWN when the scan
        holds an object (>= MIN_OBJECT_POINTS points) in which nothing was recognised.
        """
        _check_kind(kind)
        if object_id is None:
            return None  # nothing in the hand: the tool recogniser sees no tool
        if object_id not in self._vocab(kind):
            raise InputError(f"unknown {kind} '{object_id}'; known: {', '.join(self._vocab(kind))}")
        key = f"{kind}/{object_id}/{int(seed)}"
        points_key = f"points/{key}"
        if key not in self._cache:
            cloud = self.scan(object_id, int(seed))
            detections = self.recognizer(kind).find(cloud)
            vocab = set(self._vocab(kind))
            best = next((d.name for d in detections if d.name in vocab), None)
            self._cache[key] = best
            self._points[points_key] = int(len(cloud))
            self._persist()
        best = self._cache[key]
        if best is not None:
            return best
        if points_key not in self._points:  # an outcome cached before point counts were kept
            self._points[points_key] = int(len(self.scan(object_id, int(seed))))
            self._persist()
        return UNKNOWN if self._points[points_key] >= MIN_OBJECT_POINTS else None

    def confusion(self, kind: str) -> Confusion:
        """Confusion counts measured on the calibration seeds (empty scan -> 'none', an object
        not recognised -> 'unknown')."""
        _check_kind(kind)
        if kind not in self._confusions:
            labels = (*self._vocab(kind), NO_TOOL, UNKNOWN)
            pairs: list[tuple[str | None, str | None]] = [
                (obj, self.decide(obj, kind, s)) for obj in self._vocab(kind) for s in self.calibration_seeds
            ]
            if kind == "tool":
                pairs += [(None, None)] * len(self.calibration_seeds)  # bare hand: no tool scanned
            self._confusions[kind] = Confusion.from_pairs(pairs, labels)
        return self._confusions[kind]


def confusion_from_accuracy(
    accuracy: Mapping[str, float], *, n: int = 100, similar: Mapping[str, Sequence[str]] | None = None,
    none_label: bool = True,
) -> Confusion:
    """A confusion matrix with the given per-object accuracy; errors go to `similar` objects.

    For use when no recogniser can be run: the source of the accuracies must be reported.
    """
    labels = (*accuracy, NO_TOOL) if none_label else tuple(accuracy)
    m = np.zeros((len(labels), len(labels)))
    for i, k in enumerate(accuracy):
        hit = int(round(accuracy[k] * n))
        m[i, i] = hit
        others = list((similar or {}).get(k, ())) or [x for x in accuracy if x != k]
        miss = n - hit
        if none_label:  # a fifth of the errors: nothing recognised
            m[i, labels.index(NO_TOOL)] += miss // 5
            miss -= miss // 5
        for j, o in enumerate(others):
            m[i, labels.index(o)] += miss // len(others) + (1 if j < miss % len(others) else 0)
    if none_label:
        m[labels.index(NO_TOOL), labels.index(NO_TOOL)] = n
    return Confusion(labels, m)


# ------------------------------------------------------------------------------------------
# The simulated PAD rig (perception.sim): scans of one object on the turntable, and templates


def rig_scan(object_id: str, seed: int) -> np.ndarray:
    """One view of `object_id` on the turntable at a seeded yaw, offset and turn: (N,6) points.

    Mirrors the perception issue's Table 1 "plain" condition: the object's points above the
    turntable, extracted as the PAD rig does, in the camera frame.
    """
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.turntable import Turntable, object_views, rot_z

    spec = load_catalogue().get(object_id)
    rng = np.random.default_rng([int(seed), 9001])
    T = rot_z(float(rng.uniform(0, 2 * np.pi)))
    T[:2, 3] = rng.uniform(-0.03, 0.03, size=2)
    tt = Turntable()
    angle = float(rng.uniform(0, 2 * np.pi))
    frame = tt.view([Body(object_mesh(spec), T @ resting_pose(spec), object_id)], angle,
                    seed=int(rng.integers(2**31 - 1)))
    return object_views(tt, [frame], [angle])[0]


def rig_templates(
    objects: Sequence[str], *, seed: int = 12345, n_views: int = 4, cache_dir: str | os.PathLike[str] | None = None,
) -> dict[str, list[np.ndarray]]:
    """Per object, `n_views` turntable views over a full turn (the paper's template extraction).

    cache_dir: where an object's views are kept once rendered (one ``.npz`` per object), under a
    key made of its mesh, its resting pose, the turntable, the seed, the view count and the code
    that renders and extracts them, so a change to any of these renders again.
    """
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.turntable import Turntable, object_views

    cat = load_catalogue()
    tt = Turntable()
    code = _template_code() if cache_dir is not None else b""  # read once: the same for every object
    out: dict[str, list[np.ndarray]] = {}
    for o in objects:
        spec = cat.get(o)
        mesh, pose = object_mesh(spec), resting_pose(spec)
        file = None if cache_dir is None else Path(cache_dir) / f"{o}-{_template_key(mesh, pose, tt, seed, n_views, code)}.npz"
        if file is not None and file.is_file():
            try:
                with np.load(file) as z:
                    out[o] = [z[f"v{k}"] for k in range(len(z.files))]
                continue
            except (OSError, ValueError, KeyError):
                pass  # a broken cache entry: render it again over it
        frames, angles = tt.scan([Body(mesh, pose, o)], n_views, seed=seed)
        out[o] = [v for v in object_views(tt, frames, angles) if len(v) >= 30]
        if file is not None:
            _save_views(file, out[o])
    return out


#: The modules whose code makes the rig's templates (a change to any of them renders again).
_TEMPLATE_SOURCES = ("perception.sim.camera", "perception.sim.turntable", "perception.extraction",
                     "perception.clouds", "perception.meshes", "learning.evidence")


def _template_code() -> bytes:
    """The source of the modules that make the templates, concatenated."""
    import importlib.util

    out = b""
    for name in _TEMPLATE_SOURCES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin is not None and Path(spec.origin).is_file():
            out += Path(spec.origin).read_bytes()
    return out


def _template_key(mesh: Any, pose: np.ndarray, tt: Any, seed: int, n_views: int, code: bytes) -> str:
    import hashlib

    h = hashlib.sha256(f"{seed}/{n_views}/{tt!r}".encode())
    for arr in (np.asarray(mesh.vertices), np.asarray(mesh.triangles), np.asarray(mesh.vertex_colors), pose):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    h.update(code)
    return h.hexdigest()[:16]


def _save_views(file: Path, views: list[np.ndarray]) -> None:
    """Write the views beside the cache file and rename into place (parallel runs never read half a file)."""
    tmp = file.with_name(f"{file.stem}.tmp-{os.getpid()}.npz")
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {f"v{k}": v for k, v in enumerate(views)}
        np.savez(tmp, **arrays)
        os.replace(tmp, file)
    except OSError:
        pass  # a read-only cache: the views are in memory
    finally:
        tmp.unlink(missing_ok=True)


def rig_provider(
    parts: Sequence[str],
    tools: Sequence[str],
    *,
    calibration_seeds: Sequence[int],
    cache_file: str | os.PathLike[str] | None = None,
) -> RecognizerEvidence:
    """The real recogniser (one per kind, templates of that kind only) on simulated rig scans."""

    def factory(kind: str) -> Any:
        from perception.recognition import Recognizer

        templates: dict[str, Any] = dict(rig_templates(parts if kind == "part" else tools))
        return Recognizer(templates, seed=0)

    return RecognizerEvidence(
        factory, rig_scan, parts=parts, tools=tools, calibration_seeds=calibration_seeds,
        cache_file=cache_file, name="recognizer-on-sim-rig",
    )
