"""AssemblyState: Eq. 14-16 views, composition on the paper's S1 -> S2 -> S3 chain, symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domains.catalogue import Symmetry, load_catalogue
from domains.errors import InputError
from domains.se3 import euler_to_matrix, make_T, rot_z
from domains.state import AssemblyState


def test_components_round_trip_mm_deg() -> None:
    s = AssemblyState.from_mm_deg((44.1, 3.5, -35.9), (0.95, -0.74, 1.41))  # Eq. 19
    assert np.allclose(s.translation_mm, (44.1, 3.5, -35.9))
    assert np.allclose(s.euler_deg, (0.95, -0.74, 1.41))
    again = AssemblyState.from_components(s.translation, s.euler())
    assert np.allclose(again.matrix, s.matrix, atol=1e-15)


def test_gimbal_lock_state_round_trips_through_euler() -> None:
    s = AssemblyState.from_components((0.01, 0.0, 0.0), (0.3, math.pi / 2, 0.2))
    back = AssemblyState.from_components(s.translation, s.euler())
    assert s.isclose(back, tol_mm=1e-9, tol_deg=1e-7)
    assert math.isclose(s.euler_deg[1], 90.0, abs_tol=1e-6)


def test_eq16_paper_chain_s1_s2_s3() -> None:
    s0 = AssemblyState.identity()
    # Inserting: the bolt moves 43 mm along the board's X (board still): S1 (Eq. 18's truth).
    s1 = AssemblyState.compose(np.eye(4), s0, make_T(None, [0.043, 0.0, 0.0]))
    assert np.allclose(s1.translation_mm, (43.0, 0.0, 0.0)) and np.allclose(s1.euler_deg, 0.0)
    # Hammering: the bolt goes 34 mm down its own axis.
    s2 = AssemblyState.compose(np.eye(4), s1, make_T(None, [0.0, 0.0, -0.034]))
    assert np.allclose(s2.translation_mm, (43.0, 0.0, -34.0))
    # Wrenching: 30 degrees anticlockwise about its axis.
    s3 = AssemblyState.compose(np.eye(4), s2, make_T(rot_z(math.radians(30)), None))
    assert np.allclose(s3.translation_mm, (43.0, 0.0, -34.0))
    assert np.allclose(s3.euler_deg, (0.0, 0.0, 30.0))


def test_eq16_reference_motion_cancels_when_both_parts_move_together() -> None:
    s = AssemblyState.from_mm_deg((43.0, 0.0, -34.0), (0.0, 0.0, 30.0))
    # The turntable turns the whole assembly: in world terms W' = M W for both parts, i.e.
    # body-frame changes T_r = W_r^-1 M W_r and T_p = W_p^-1 M W_p.
    W_r = make_T(euler_to_matrix(0.1, 0.2, 0.3), [0.2, 0.1, 0.0])
    W_p = W_r @ s.matrix
    M = make_T(rot_z(1.0), [0.05, -0.02, 0.01])
    T_r = np.linalg.inv(W_r) @ M @ W_r
    T_p = np.linalg.inv(W_p) @ M @ W_p
    assert AssemblyState.compose(T_r, s, T_p).isclose(s, tol_mm=1e-9, tol_deg=1e-9)


def test_error_modulo_symmetry_keeps_the_observable_30_degrees() -> None:
    bolt = load_catalogue().get("bolt")  # 4-fold about Z
    s3 = AssemblyState.from_mm_deg((43, 0, -34), (0, 0, 30))
    s2 = AssemblyState.from_mm_deg((43, 0, -34))
    assert s3.error_to(s2, bolt)[1] == pytest.approx(30.0)
    assert s3.error_to(AssemblyState.from_mm_deg((43, 0, -34), (0, 0, 120))) == pytest.approx((0.0, 90.0))
    assert s3.error_to(AssemblyState.from_mm_deg((43, 0, -34), (0, 0, 120)), bolt) == pytest.approx((0.0, 0.0), abs=1e-9)
    t_mm, r_deg = s3.error_to(AssemblyState.from_mm_deg((44.1, 3.5, -35.9), (0.95, -0.74, 31.41)), bolt)
    assert t_mm == pytest.approx(math.sqrt(1.1**2 + 3.5**2 + 1.9**2))
    assert 1.0 < r_deg < 2.5


def test_error_with_symmetry_about_an_offset_axis_moves_the_translation() -> None:
    sym = Symmetry(axis=(0.0, 0.0, 1.0), order=2, point=(0.01, 0.0, 0.0))
    a = AssemblyState.identity()
    b = AssemblyState(make_T(rot_z(math.pi), [0.02, 0.0, 0.0]))  # a turned about x = 10 mm
    assert a.error_to(b, sym) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_rejects_non_rigid_matrix_and_is_read_only() -> None:
    with pytest.raises(InputError, match="rigid"):
        AssemblyState(np.diag([1.0, 2.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="4x4"):
        AssemblyState(np.eye(3))
    s = AssemblyState.identity()
    with pytest.raises(ValueError):
        s.matrix[0, 3] = 1.0


def test_to_json_matches_contract_shape() -> None:
    j = AssemblyState.from_mm_deg((-45, 0, -51)).to_json()
    assert set(j) == {"matrix", "translation_mm", "euler_deg"}
    assert np.allclose(j["translation_mm"], (-45, 0, -51)) and len(j["matrix"]) == 4


def test_pickles_for_worker_processes() -> None:
    import pickle

    s = AssemblyState.from_mm_deg((43, 0, -34), (0, 0, 30))
    back = pickle.loads(pickle.dumps(s))
    assert np.array_equal(back.matrix, s.matrix) and not back.matrix.flags.writeable


def test_marker_frame_state_per_eq26() -> None:
    cat = load_catalogue()
    board, bolt = cat.get("baseboard"), cat.get("bolt")
    s2 = AssemblyState.from_mm_deg((43, 0, -34))
    m = s2.in_marker_frames(board.marker_T, bolt.marker_T)
    # Board marker at (0, 15, 0) on the top face, bolt marker on the head top 44 mm above its frame.
    assert np.allclose(m.translation_mm, (43.0, -15.0, 10.0))
    # Back to model frames.
    back = AssemblyState(board.marker_T @ m.matrix @ np.linalg.inv(bolt.marker_T))
    assert back.isclose(s2, tol_mm=1e-9, tol_deg=1e-9)
