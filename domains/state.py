"""Assembly states (paper 3.4): the pose of the non-reference part in the reference part's frame.

`AssemblyState.matrix` is the 4x4 T of Eq. 14 in metres; Euler angles follow Eq. 15
(psi about X, theta about Y, phi about Z; R = Rz(phi) Ry(theta) Rx(psi)); Eq. 16 composes a
state with the pose changes of the two parts during an action.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.catalogue import ObjectSpec, Symmetry
from domains.errors import InputError
from domains.se3 import (
    check_rigid,
    euler_to_matrix,
    inv_T,
    make_T,
    matrix_to_euler,
    rotation_angle,
)

#: Orthonormality tolerance for a state matrix.
RIGID_TOL = 1e-6

SymmetryLike = Symmetry | ObjectSpec | Iterable[np.ndarray] | None


@dataclass(frozen=True, eq=False)
class AssemblyState:
    """S = T_reference_part: (4, 4) rigid pose in metres (read-only copy of what was given)."""

    matrix: np.ndarray

    def __post_init__(self) -> None:
        M = check_rigid(self.matrix, "assembly state matrix", RIGID_TOL).copy()
        M[3] = (0.0, 0.0, 0.0, 1.0)
        M.setflags(write=False)
        object.__setattr__(self, "matrix", M)  # frozen: store the validated read-only copy

    def __reduce__(self) -> tuple[Any, ...]:
        return (AssemblyState, (np.array(self.matrix),))  # re-validated and read-only again

    # --- construction -----------------------------------------------------------------------

    @classmethod
    def from_matrix(cls, matrix: np.ndarray | Sequence[Sequence[float]]) -> AssemblyState:
        """From a (4, 4) rigid matrix in metres."""
        return cls(np.asarray(matrix, dtype=np.float64))

    @classmethod
    def from_components(
        cls, translation_m: Sequence[float] | np.ndarray, euler_rad: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    ) -> AssemblyState:
        """From (Dx, Dy, Dz) in m and (psi, theta, phi) in rad (Eq. 14-15)."""
        psi, theta, phi = (float(a) for a in euler_rad)
        return cls(make_T(euler_to_matrix(psi, theta, phi), translation_m))

    @classmethod
    def from_mm_deg(
        cls, translation_mm: Sequence[float] | np.ndarray, euler_deg: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    ) -> AssemblyState:
        """From the report form: (Dx, Dy, Dz) in mm and (psi, theta, phi) in degrees."""
        return cls.from_components(
            [float(x) / 1000.0 for x in translation_mm], [math.radians(float(a)) for a in euler_deg]
        )

    @classmethod
    def identity(cls) -> AssemblyState:
        """S0 of Eq. 17: both parts in the same frame."""
        return cls(np.eye(4))

    @classmethod
    def compose(
        cls, T_r: np.ndarray, S_prev: AssemblyState | np.ndarray, T_p: np.ndarray
    ) -> AssemblyState:
        """Eq. 16: S_i = T_r^-1 S_{i-1} T_p.

        T_r, T_p: (4, 4) pose changes of the reference and of the non-reference part during
        the action, each in that part's own frame (new pose = old pose @ T).
        """
        prev = S_prev.matrix if isinstance(S_prev, AssemblyState) else np.asarray(S_prev, dtype=np.float64)
        Tr = check_rigid(T_r, "T_r", RIGID_TOL)
        Tp = check_rigid(T_p, "T_p", RIGID_TOL)
        return cls(inv_T(Tr) @ prev @ Tp)

    # --- views ------------------------------------------------------------------------------

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation R of Eq. 14."""
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        """(3,) translation (Dx, Dy, Dz) in m."""
        return self.matrix[:3, 3]

    def euler(self) -> tuple[float, float, float]:
        """(psi, theta, phi) in rad per Eq. 15."""
        return matrix_to_euler(self.matrix)

    @property
    def translation_mm(self) -> tuple[float, float, float]:
        """(Dx, Dy, Dz) in mm, for reports."""
        t = self.matrix[:3, 3] * 1000.0 + 0.0
        return (float(t[0]), float(t[1]), float(t[2]))

    @property
    def euler_deg(self) -> tuple[float, float, float]:
        """(psi, theta, phi) in degrees, for reports."""
        psi, theta, phi = self.euler()
        # + 0.0 turns -0.0 into 0.0 for reports.
        return (math.degrees(psi) + 0.0, math.degrees(theta) + 0.0, math.degrees(phi) + 0.0)

    def in_marker_frames(self, T_r2a: np.ndarray, T_p2a: np.ndarray) -> AssemblyState:
        """Eq. 26's state between the AR markers: (T_r2a)^-1 S T_p2a.

        T_r2a, T_p2a: (4, 4) marker pose in the reference's / the part's model frame
        (`ObjectSpec.marker_T`; a composite reference uses its first part's marker).
        """
        Tr = check_rigid(T_r2a, "T_r2a", RIGID_TOL)
        Tp = check_rigid(T_p2a, "T_p2a", RIGID_TOL)
        return AssemblyState(inv_T(Tr) @ self.matrix @ Tp)

    def inverse(self) -> AssemblyState:
        """The reference part's pose in the part's frame."""
        return AssemblyState(inv_T(self.matrix))

    def __matmul__(self, other: AssemblyState) -> AssemblyState:
        return AssemblyState(self.matrix @ other.matrix)

    # --- comparison -------------------------------------------------------------------------

    def error_to(self, other: AssemblyState | np.ndarray, symmetry: SymmetryLike = None) -> tuple[float, float]:
        """(translation error in mm, rotation error in degrees) to `other`.

        symmetry: the part's rotational symmetry (a Symmetry, its catalogue ObjectSpec, or the
        (4, 4) model-frame motions); `other` is compared with each symmetric equivalent
        other @ G and the one with the smallest rotation error (then translation) is kept.
        """
        B = other.matrix if isinstance(other, AssemblyState) else check_rigid(other, "state", RIGID_TOL)
        best: tuple[float, float] | None = None
        for G in _symmetry_motions(symmetry):
            Bg = B @ G
            t_mm = float(np.linalg.norm(self.matrix[:3, 3] - Bg[:3, 3])) * 1000.0
            r_deg = math.degrees(rotation_angle(self.rotation.T @ Bg[:3, :3]))
            if best is None or (r_deg, t_mm) < (best[1], best[0]):
                best = (t_mm, r_deg)
        assert best is not None
        return best

    def isclose(self, other: AssemblyState, *, tol_mm: float = 1e-6, tol_deg: float = 1e-6) -> bool:
        """True when both errors of error_to(other) are within the tolerances."""
        t, r = self.error_to(other)
        return t <= tol_mm and r <= tol_deg

    # --- JSON -------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """{"matrix", "translation_mm", "euler_deg"} as in a skill script (docs/formats.md)."""
        return {
            "matrix": [[float(x) for x in row] for row in self.matrix],
            "translation_mm": list(self.translation_mm),
            "euler_deg": list(self.euler_deg),
        }

    def __repr__(self) -> str:
        t = ", ".join(f"{x:.3f}" for x in self.translation_mm)
        e = ", ".join(f"{x:.3f}" for x in self.euler_deg)
        return f"AssemblyState(translation_mm=({t}), euler_deg=({e}))"


def _symmetry_motions(symmetry: SymmetryLike) -> list[np.ndarray]:
    if symmetry is None:
        return [np.eye(4)]
    if isinstance(symmetry, ObjectSpec):
        return symmetry.symmetry.rotations()
    if isinstance(symmetry, Symmetry):
        return symmetry.rotations()
    motions = [check_rigid(G, "symmetry motion", RIGID_TOL) for G in symmetry]
    if not motions:
        raise InputError("symmetry: give at least one motion (the identity)")
    return motions
