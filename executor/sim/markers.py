"""AR-marker tracking of part poses with the paper's noise (about 1.5 mm and 1.5 degrees std).

The robot never reads a part's pose from the simulator: it sees the marker frame with noise and
maps it back to the model frame with the catalogue's model-to-marker transform (Eq. 26). The
error of one frame is split into a bias held for one look (lighting, viewpoint) and per-frame
jitter; a look averages a few frames, which removes only the jitter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from domains.errors import PadError
from domains.se3 import FloatArray, inv_T
from executor.sim.world import World

#: A marker is seen while its normal is within this angle (rad) of the camera's view axis.
MAX_VIEW_ANGLE = np.deg2rad(70.0)


class PerceptionLost(PadError):
    """No marker of the object is visible (cause ``perception``)."""

    exit_code = 1


@dataclass(frozen=True)
class MarkerNoise:
    """Per-frame marker error: total std of position (m) and rotation (rad); share held per look."""

    sigma_pos: float = 0.0015
    sigma_rot: float = float(np.deg2rad(1.5))
    bias_share: float = 0.5  # fraction of the variance that does not average out within a look
    frames: int = 10  # frames averaged per look
    looks: int = 5  # looks (each with its own bias) averaged per observation


class MarkerTracker:
    """Observes objects of a World through their markers with seeded noise."""

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        noise: MarkerNoise | None = None,
        view_dir: FloatArray | None = None,
    ) -> None:
        self.world = world
        self.rng = rng
        self.noise = noise or MarkerNoise()
        # the camera looks down (and a little forward) at the workcell
        v = np.array([0.3, 0.0, -1.0]) if view_dir is None else np.asarray(view_dir, dtype=float)
        self.view_dir = v / np.linalg.norm(v)

    def observe_marker(self, oid: str) -> tuple[FloatArray, int]:
        """(observed T_base_marker, marker index) of the best-visible marker of ``oid``."""
        obj = self.world.objects[oid]
        T_model = self.world.pose(oid)
        best, best_k = -np.inf, -1
        for k, M in enumerate(obj.markers):
            normal = (T_model @ M)[:3, 2]
            facing = float(-normal @ self.view_dir)
            if facing > best:
                best, best_k = facing, k
        if best_k < 0 or best < np.cos(MAX_VIEW_ANGLE):
            raise PerceptionLost(f"no marker of {oid} is visible")
        T_true = T_model @ obj.markers[best_k]
        n = self.noise
        sb_p, sj_p = np.sqrt(n.bias_share) * n.sigma_pos, np.sqrt(1 - n.bias_share) * n.sigma_pos
        sb_r, sj_r = np.sqrt(n.bias_share) * n.sigma_rot, np.sqrt(1 - n.bias_share) * n.sigma_rot
        frames = max(1, n.frames)
        dp = self.rng.normal(0.0, sb_p, 3) + self.rng.normal(0.0, sj_p, (frames, 3)).mean(axis=0)
        dr = self.rng.normal(0.0, sb_r, 3) + self.rng.normal(0.0, sj_r, (frames, 3)).mean(axis=0)
        T = T_true.copy()
        T[:3, :3] = Rotation.from_rotvec(dr).as_matrix() @ T_true[:3, :3]
        T[:3, 3] = T_true[:3, 3] + dp
        return T, best_k

    def observe(self, oid: str, looks: int | None = None) -> FloatArray:
        """Observed model-frame pose (4x4, base frame) of ``oid``: marker pose @ inv_T(T_model_marker) (Eq. 26).

        The mean of ``looks`` looks (default ``noise.looks``; positions averaged, rotations by
        the chordal mean).
        """
        poses = []
        for _ in range(max(1, self.noise.looks if looks is None else looks)):
            T_marker, k = self.observe_marker(oid)
            poses.append(T_marker @ inv_T(self.world.objects[oid].markers[k]))
        T = np.eye(4)
        T[:3, 3] = np.mean([P[:3, 3] for P in poses], axis=0)
        T[:3, :3] = Rotation.from_matrix(np.stack([P[:3, :3] for P in poses])).mean().as_matrix()
        return T
