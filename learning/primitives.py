"""Primitive actions from kinesthetic teaching: GMM/GMR over (time, gripper pose in the part frame).

Paper 3.1 and 5: every demonstration is normalised to ``n_steps`` samples, a 3-component GMM
is fitted over (time, pose), GMR gives the generalised trajectory with its covariance, and
Eq. 25 maps it into the robot base frame for a new pose of the reference part.

Orientation is encoded in the tangent space of a reference quaternion q_ref (the Markley mean
of all demonstrated orientations): v = Log(q_ref^-1 q) (rotation vector, rad), so q and -q give
the same v and the GMM never sees the Euler-angle wrap-around.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from domains.errors import InputError
from domains.files import write_atomic
from domains.se3 import check_rigid, matrix_to_euler, quat_to_matrix
from learning.gmr import Mixture, fit_mixture, regress

FloatArray = NDArray[np.float64]

FORMAT = "pad.primitive/1"
META_FILE = "primitive.json"
ARRAYS_FILE = "primitive.npz"


class PrimitiveError(InputError):
    """Demonstrations, a part pose or a saved primitive are malformed."""


@dataclass(frozen=True)
class Trajectory:
    """A generalised gripper trajectory in the robot base frame.

    times (n,) s from the start; poses (n, 4, 4) T_base_gripper (m); covariances (n, 6, 6) over
    [position (m), rotation (rad)] both in the base frame, the rotation part as a left
    perturbation of the mean: R = Exp(delta) R_mean.
    """

    times: FloatArray
    poses: FloatArray
    covariances: FloatArray

    @property
    def positions(self) -> FloatArray:
        """(n, 3) gripper positions in the base frame (m)."""
        return np.asarray(self.poses[:, :3, 3])

    @property
    def position_std(self) -> FloatArray:
        """(n, 3) standard deviation of the position along the base axes (m)."""
        return np.sqrt(np.clip(np.diagonal(self.covariances[:, :3, :3], axis1=1, axis2=2), 0.0, None))


def _wxyz_to_rot(q: FloatArray) -> Rotation:
    """scipy Rotation from (n, 4) quaternions in w, x, y, z order."""
    return Rotation.from_quat(np.asarray(q)[:, [1, 2, 3, 0]])


def _skew(v: FloatArray) -> FloatArray:
    """(n, 3, 3) cross-product matrices of (n, 3) vectors."""
    out = np.zeros((v.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def right_jacobian(v: FloatArray) -> FloatArray:
    """SO(3) right Jacobian J_r(v) for (n, 3) rotation vectors: Exp(v + d) ~ Exp(v) Exp(J_r d)."""
    v = np.atleast_2d(np.asarray(v, dtype=float))
    theta = np.linalg.norm(v, axis=1)
    K = _skew(v)
    K2 = K @ K
    small = theta < 1e-6
    th = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(th)) / th**2)
    b = np.where(small, 1.0 / 6.0, (th - np.sin(th)) / th**3)
    return np.asarray(np.eye(3)[None] - a[:, None, None] * K + b[:, None, None] * K2)


def validate_demos(demos: Sequence[Any]) -> list[FloatArray]:
    """Check every demo is a finite (T>=2, 8) array with increasing time and usable quaternions."""
    if isinstance(demos, np.ndarray) and demos.ndim == 2:
        demos = [demos]
    demos = list(demos)
    if not demos:
        raise PrimitiveError("no demonstrations given")
    out: list[FloatArray] = []
    for i, d in enumerate(demos):
        arr = np.asarray(d, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 8:
            raise PrimitiveError(
                f"demonstration {i} must be (T, 8) columns t,x,y,z,qw,qx,qy,qz; got shape {arr.shape}"
            )
        if arr.shape[0] < 2:
            raise PrimitiveError(f"demonstration {i} has {arr.shape[0]} samples; need at least 2")
        if not np.all(np.isfinite(arr)):
            raise PrimitiveError(f"demonstration {i} contains NaN or infinite values")
        if np.any(np.diff(arr[:, 0]) <= 0):
            raise PrimitiveError(f"demonstration {i}: time column must be strictly increasing")
        norms = np.linalg.norm(arr[:, 4:8], axis=1)
        if np.any(norms < 1e-6):
            raise PrimitiveError(f"demonstration {i} has a zero quaternion")
        arr = arr.copy()
        arr[:, 4:8] /= norms[:, None]
        out.append(arr)
    return out


def normalize_demo(demo: FloatArray, n_steps: int) -> FloatArray:
    """Resample one (T, 8) demo to ``n_steps`` samples evenly spaced in its own duration.

    Positions are interpolated linearly, orientations with slerp (shortest arc, so q/-q flips
    inside a recording do no harm); the time column keeps the demo's own seconds from 0.
    """
    t = demo[:, 0] - demo[0, 0]
    ts = np.linspace(0.0, t[-1], n_steps)
    pos = np.stack([np.interp(ts, t, demo[:, 1 + j]) for j in range(3)], axis=1)
    rots = Slerp(t, _wxyz_to_rot(demo[:, 4:8]))(ts)
    q = rots.as_quat()[:, [3, 0, 1, 2]]
    return np.column_stack([ts, pos, q])


def _align_sign(q: FloatArray, ref: FloatArray) -> FloatArray:
    """Flip each (n, 4) quaternion onto the hemisphere of ``ref`` (4,)."""
    s = np.where(q @ ref < 0.0, -1.0, 1.0)
    return q * s[:, None]


@dataclass(frozen=True)
class Primitive:
    """A learned primitive action: GMM over (t, x, y, z, v) with v the rotation vector about q_ref.

    ``demos`` keeps the normalised demonstrations (M, n_steps, 8) for plots and inspection.
    """

    mixture: Mixture
    q_ref: FloatArray  # (4,) w, x, y, z
    duration: float  # s, mean demo duration
    n_steps: int
    demos: FloatArray
    action: str | None = None
    seed: int = 0

    @property
    def n_demos(self) -> int:
        """How many demonstrations the primitive was learned from."""
        return int(self.demos.shape[0])

    @property
    def n_components(self) -> int:
        """Number of Gaussians of the GMM."""
        return self.mixture.n_components

    @classmethod
    def fit(
        cls,
        demos: Sequence[Any],
        n_components: int = 3,
        n_steps: int = 40,
        *,
        action: str | None = None,
        seed: int = 0,
    ) -> Primitive:
        """Learn from demos, each (T, 8) `t, x, y, z, qw, qx, qy, qz` of the gripper in the part frame (s, m)."""
        if n_steps < 2:
            raise PrimitiveError(f"n_steps must be >= 2, got {n_steps}")
        checked = validate_demos(demos)
        durations = np.array([d[-1, 0] - d[0, 0] for d in checked])
        duration = float(durations.mean())
        normed = np.stack([normalize_demo(d, n_steps) for d in checked])  # (M, n, 8)
        # the GMM sees one common time axis: each demo's phase times the mean duration
        phase_t = np.linspace(0.0, duration, n_steps)
        normed[:, :, 0] = phase_t[None, :]
        all_q = normed[:, :, 4:8].reshape(-1, 4)
        ref_rot = _wxyz_to_rot(all_q).mean()  # Markley mean: invariant to q/-q
        q_ref = ref_rot.as_quat()[[3, 0, 1, 2]]
        if q_ref[0] < 0:
            q_ref = -q_ref
        normed[:, :, 4:8] = _align_sign(all_q, q_ref).reshape(normed.shape[0], n_steps, 4)
        v = (ref_rot.inv() * _wxyz_to_rot(all_q)).as_rotvec()
        data = np.column_stack([np.tile(phase_t, normed.shape[0]), normed[:, :, 1:4].reshape(-1, 3), v])
        mixture = fit_mixture(data, n_components, seed=seed)
        return cls(
            mixture=mixture, q_ref=q_ref, duration=duration, n_steps=int(n_steps),
            demos=normed, action=action, seed=int(seed),
        )

    def times(self, n_steps: int | None = None) -> FloatArray:
        """(n,) query times (s) spanning the mean duration."""
        n = self.n_steps if n_steps is None else int(n_steps)
        if n < 2:
            raise PrimitiveError(f"n_steps must be >= 2, got {n}")
        return np.linspace(0.0, self.duration, n)

    def regress(self, n_steps: int | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """GMR in the encoding space: times (n,), mean (n, 6) [x, y, z, v], covariance (n, 6, 6)."""
        t = self.times(n_steps)
        mean, cov = regress(self.mixture, t)
        return t, mean, cov

    def generalize(self, T_base_part: Any, n_steps: int | None = None) -> Trajectory:
        """The generalised trajectory for the part at ``T_base_part`` (4x4, m): Eq. 25.

        T_base_gripper = T_base_part @ T_part_gripper; covariances are carried through the
        same rotation (position) and the rotation-vector Jacobian (orientation).
        """
        T_bp = check_rigid(T_base_part, "T_base_part")
        t, mean, cov = self.regress(n_steps)
        n = t.shape[0]
        ref = _wxyz_to_rot(self.q_ref[None, :])[0]
        R_pg = (ref * Rotation.from_rotvec(mean[:, 3:6])).as_matrix()  # (n, 3, 3)
        T_pg = np.tile(np.eye(4), (n, 1, 1))
        T_pg[:, :3, :3] = R_pg
        T_pg[:, :3, 3] = mean[:, :3]
        poses = T_bp[None] @ T_pg
        R_bp = T_bp[:3, :3]
        A = np.zeros((n, 6, 6))
        A[:, :3, :3] = R_bp
        A[:, 3:, 3:] = R_bp[None] @ R_pg @ right_jacobian(mean[:, 3:6])
        covs = A @ cov @ np.transpose(A, (0, 2, 1))
        covs = 0.5 * (covs + np.transpose(covs, (0, 2, 1)))
        return Trajectory(times=t, poses=poses, covariances=covs)

    # ---- persistence: JSON + npz only (a model file must never be able to run code) ----
    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``primitive.json`` and ``primitive.npz`` into ``directory``; returns the folder."""
        out = Path(directory)
        meta = {
            "format": FORMAT,
            "action": self.action,
            "n_demos": self.n_demos,
            "n_steps": self.n_steps,
            "n_components": self.n_components,
            "duration_s": self.duration,
            "q_ref_wxyz": [float(x) for x in self.q_ref],
            "seed": self.seed,
            "encoding": "t, x, y, z (m), rotation vector Log(q_ref^-1 q) (rad); gripper in the part frame",
            "arrays": ARRAYS_FILE,
        }
        import io

        buf = io.BytesIO()
        np.savez(
            buf,
            weights=self.mixture.weights,
            means=self.mixture.means,
            covariances=self.mixture.covariances,
            demos=self.demos,
        )
        write_atomic(out / ARRAYS_FILE, buf.getvalue())
        write_atomic(out / META_FILE, json.dumps(meta, indent=2) + "\n")
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> Primitive:
        """Read a primitive written by :meth:`save`."""
        folder = Path(directory)
        meta_path, arr_path = folder / META_FILE, folder / ARRAYS_FILE
        for p in (meta_path, arr_path):
            if not p.is_file():
                raise PrimitiveError(f"{p}: missing (a primitive folder holds {META_FILE} and {ARRAYS_FILE})")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise PrimitiveError(f"{meta_path}: not valid JSON ({err})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise PrimitiveError(f"{meta_path}: format must be '{FORMAT}'")
        try:
            with np.load(arr_path, allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k], dtype=float) for k in ("weights", "means", "covariances", "demos")}
        except (KeyError, ValueError, OSError) as err:
            raise PrimitiveError(f"{arr_path}: unreadable primitive arrays ({err})") from None
        K = arrays["weights"].shape[0]
        if arrays["means"].shape != (K, 7) or arrays["covariances"].shape != (K, 7, 7):
            raise PrimitiveError(f"{arr_path}: GMM arrays have inconsistent shapes")
        try:
            q_ref = np.asarray(meta["q_ref_wxyz"], dtype=float)
            duration = float(meta["duration_s"])
            n_steps = int(meta["n_steps"])
        except (KeyError, TypeError, ValueError) as err:
            raise PrimitiveError(f"{meta_path}: missing or bad field ({err})") from None
        if q_ref.shape != (4,) or duration <= 0 or n_steps < 2:
            raise PrimitiveError(f"{meta_path}: bad q_ref_wxyz, duration_s or n_steps")
        action = meta.get("action")
        return cls(
            mixture=Mixture(arrays["weights"], arrays["means"], arrays["covariances"]),
            q_ref=q_ref / np.linalg.norm(q_ref), duration=duration, n_steps=n_steps,
            demos=arrays["demos"], action=None if action is None else str(action),
            seed=int(meta.get("seed", 0)),
        )


def euler_xyz(poses_or_quats: FloatArray) -> FloatArray:
    """Paper Eq. 15 angles (psi, theta, phi) in rad, (n, 3), unwrapped along the sequence.

    Takes (n, 4, 4) poses or (n, 4) w, x, y, z quaternions; for display only.
    """
    arr = np.asarray(poses_or_quats, dtype=float)
    mats = arr if arr.ndim == 3 else np.stack([quat_to_matrix(q) for q in arr])
    return np.asarray(np.unwrap(np.array([matrix_to_euler(m) for m in mats]), axis=0))
