"""Initial scenes: the baseboard on the workstation and the parts beside it, in seeded random poses."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from domains.catalogue import Catalogue
from domains.se3 import FloatArray, rot_z_T, trans
from executor.sim.contacts import footprint_of, part_extent_of

#: The workstation (robots/baxter/scene.xml) in the base frame; robot-less worlds use the same.
WORKSTATION = trans(0.65, 0.0, -0.15)
#: Where loose parts stand (relative to the workstation) and where the first tool rests; each
#: further tool lies beside the one before it, farther out on the right, ``TOOL_GAP`` m between
#: their footprints (tools laid end to end a fixed step apart overlapped: the long wrench under
#: the screwdriver, which fell once the wrench was taken).
PART_SLOTS = {"bolt": (-0.02, 0.17), "nut": (0.06, 0.15), "screw": (0.04, 0.22)}
TOOL_REST = (0.05, -0.35)
TOOL_GAP = 0.03


@dataclass(frozen=True)
class Setup:
    """The initial scene: model-frame poses (base frame) of every object; ``fixed`` ones never move."""

    placements: Mapping[str, FloatArray]
    fixed: tuple[str, ...] = ("baseboard",)
    rests: Mapping[str, FloatArray] = field(
        default_factory=dict
    )  # where the operator puts tools back


def random_setup(
    catalogue: Catalogue,
    objects: Iterable[str],
    rng: np.random.Generator,
    *,
    board_xy: float = 0.03,
    board_yaw: float = np.deg2rad(15.0),
    part_xy: float = 0.02,
    workstation: FloatArray = WORKSTATION,
) -> Setup:
    """Baseboard within ``board_xy`` m and ``board_yaw`` rad of the workstation; parts upright beside it."""
    placements: dict[str, FloatArray] = {}
    rests: dict[str, FloatArray] = {}
    edge: float | None = None  # the last tool's right edge (y, relative to the workstation)
    for oid in objects:
        spec = catalogue.get(oid)
        lo, _, _ = part_extent_of(spec)
        if oid == "baseboard":
            dx, dy = rng.uniform(-board_xy, board_xy, 2)
            placements[oid] = (
                workstation @ trans(dx, dy, -lo) @ rot_z_T(rng.uniform(-board_yaw, board_yaw))
            )
        elif spec.kind == "part":
            sx, sy = PART_SLOTS.get(oid, (0.0, 0.12 + 0.05 * len(placements)))
            dx, dy = rng.uniform(-part_xy, part_xy, 2)
            placements[oid] = (
                workstation @ trans(sx + dx, sy + dy, -lo) @ rot_z_T(rng.uniform(-np.pi, np.pi))
            )
        else:
            # tools wait on the table out of the way until the operator mounts them, side by side
            _, _, y_lo, y_hi = footprint_of(spec)
            y = TOOL_REST[1] if edge is None else edge - TOOL_GAP - y_hi
            edge = y + y_lo
            T = workstation @ trans(TOOL_REST[0], y, 0.0)
            placements[oid] = T
            rests[oid] = T
    return Setup(placements=placements, fixed=("baseboard",), rests=rests)
