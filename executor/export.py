"""Joint trajectories for a real robot (``pad execute --export FILE.npz``): per arm, at 100 Hz.

The file holds ``t`` (n,) in s, and for every arm ``<arm>`` (n, 7) joint angles in rad with
``<arm>_joints`` (7,) their names, resampled onto a uniform 100 Hz grid.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from domains.errors import InputError
from domains.files import write_atomic
from executor.motion import CONTROL_HZ, JointLog
from robots import Robot


def export_npz(log: JointLog, robot: Robot, path: str | Path) -> Path:
    """Write the logged joint positions as .npz (atomically); returns the path."""
    p = Path(path)
    if p.suffix != ".npz":
        raise InputError(f"{p}: the export file must end in .npz")
    if not log.t:
        raise InputError("nothing to export: no motion was executed")
    t = np.asarray(log.t, dtype=float)
    t = t - t[0]
    grid = np.arange(0.0, t[-1] + 0.5 / CONTROL_HZ, 1.0 / CONTROL_HZ)
    arrays: dict[str, np.ndarray] = {"t": grid, "rate_hz": np.array(CONTROL_HZ)}
    for name, arm in robot.arms.items():
        q = np.asarray(log.q.get(name, []), dtype=float)
        if len(q) != len(t):
            continue
        arrays[name] = np.column_stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])])
        arrays[f"{name}_joints"] = np.array(arm.joints)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return write_atomic(p, buf.getvalue())
