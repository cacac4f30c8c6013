"""Primitive actions: GMM/GMR fit, generalisation (Eq. 25), persistence, bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from domains.errors import InputError
from learning.primitives import Primitive, Trajectory, euler_xyz, normalize_demo


def _true_path(s: np.ndarray) -> np.ndarray:
    """A curved reference path in the part frame (m) for phase s in [0, 1]."""
    return np.column_stack([0.10 * (1 - s), 0.03 * np.sin(np.pi * s), 0.05 + 0.15 * (1 - s) ** 2])


def _demos(n: int = 8, seed: int = 0, flips: bool = False) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    flip_rng = np.random.default_rng(seed + 100)  # separate stream: flips must not change the demos
    out = []
    for m in range(n):
        T = 60 + 7 * m
        dur = 2.0 + 0.2 * rng.standard_normal()
        t = np.linspace(0.0, dur, T)
        s = t / dur
        p = _true_path(s) + rng.normal(0.0, 0.004, 3)[None, :] * (1 - s[:, None])
        ang = 0.4 * s + rng.normal(0.0, 0.02)
        rot = Rotation.from_rotvec(np.outer(ang, [0.0, 0.0, 1.0])) * Rotation.from_rotvec([np.pi, 0, 0])
        q = rot.as_quat()[:, [3, 0, 1, 2]]
        if flips:
            q = q * np.where(flip_rng.random(T) < 0.5, -1.0, 1.0)[:, None]
        out.append(np.column_stack([t + 5.0 * m, p, q]))  # time offsets must not matter
    return out


def test_fit_recovers_mean_path_within_tolerance() -> None:
    prim = Primitive.fit(_demos(), n_components=3, n_steps=40)
    traj = prim.generalize(np.eye(4))
    s = np.linspace(0, 1, 40)
    err = np.linalg.norm(traj.positions - _true_path(s), axis=1)
    assert err.max() < 0.01
    assert err.mean() < 0.005
    # orientation: mean final rotation about z is ~0.4 rad on top of the flip about x
    R_end = Rotation.from_matrix(traj.poses[-1, :3, :3]) * Rotation.from_rotvec([np.pi, 0, 0]).inv()
    assert abs(R_end.as_rotvec()[2] - 0.4) < 0.03


def test_trajectory_shapes_and_types() -> None:
    prim = Primitive.fit(_demos(4))
    traj = prim.generalize(np.eye(4))
    assert isinstance(traj, Trajectory)
    assert traj.times.shape == (40,) and traj.poses.shape == (40, 4, 4) and traj.covariances.shape == (40, 6, 6)
    assert np.all(np.diff(traj.times) > 0)
    assert np.all(np.linalg.eigvalsh(traj.covariances) > -1e-12)
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.times = np.zeros(3)  # type: ignore[misc]


def test_generalize_under_new_part_pose_is_transformed_trajectory() -> None:
    prim = Primitive.fit(_demos())
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.5, 1.2]).as_matrix()
    T[:3, 3] = [0.7, -0.2, 0.1]
    local = prim.generalize(np.eye(4))
    moved = prim.generalize(T)
    assert np.allclose(moved.poses, T[None] @ local.poses, atol=1e-12)
    R6 = np.zeros((6, 6))
    R6[:3, :3] = R6[3:, 3:] = T[:3, :3]
    assert np.allclose(moved.covariances, R6[None] @ local.covariances @ R6.T[None], atol=1e-15)
    assert np.allclose(moved.times, local.times)


def test_rotation_covariance_matches_monte_carlo_of_encoding() -> None:
    prim = Primitive.fit(_demos())
    _, mean, cov = prim.regress()
    k = 20
    rng = np.random.default_rng(1)
    samples = rng.multivariate_normal(mean[k], cov[k], size=20000)
    ref = Rotation.from_quat(prim.q_ref[[1, 2, 3, 0]])
    R_mean = ref * Rotation.from_rotvec(mean[k, 3:])
    delta = (ref * Rotation.from_rotvec(samples[:, 3:]) * R_mean.inv()).as_rotvec()
    emp = np.cov(delta, rowvar=False)
    traj = prim.generalize(np.eye(4))
    assert np.allclose(emp, traj.covariances[k, 3:, 3:], rtol=0.1, atol=1e-7)


def test_quaternion_sign_flips_do_not_change_the_primitive() -> None:
    a = Primitive.fit(_demos(flips=False)).generalize(np.eye(4))
    b = Primitive.fit(_demos(flips=True)).generalize(np.eye(4))
    assert np.allclose(a.poses, b.poses, atol=1e-9)
    assert np.allclose(a.covariances, b.covariances, atol=1e-12)


def test_normalize_demo_resamples_to_n_steps_with_unit_quaternions() -> None:
    d = _demos(1)[0]
    n = normalize_demo(d, 40)
    assert n.shape == (40, 8)
    assert n[0, 0] == 0.0 and np.isclose(n[-1, 0], d[-1, 0] - d[0, 0])
    assert np.allclose(np.linalg.norm(n[:, 4:], axis=1), 1.0)
    assert np.allclose(n[[0, -1], 1:4], d[[0, -1], 1:4])


def test_save_load_round_trip_is_exact_and_pickle_free(tmp_path) -> None:
    prim = Primitive.fit(_demos(), action="hammering", seed=3)
    prim.save(tmp_path / "hammering")
    meta = json.loads((tmp_path / "hammering" / "primitive.json").read_text())
    assert meta["format"] == "pad.primitive/1" and meta["action"] == "hammering" and meta["n_demos"] == 8
    with np.load(tmp_path / "hammering" / "primitive.npz", allow_pickle=False) as z:
        assert set(z.files) == {"weights", "means", "covariances", "demos"}
    back = Primitive.load(tmp_path / "hammering")
    assert back.action == "hammering" and back.n_demos == 8 and back.seed == 3
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.1, 0.0]
    a, b = prim.generalize(T), back.generalize(T)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.covariances, b.covariances)


def test_same_seed_same_primitive() -> None:
    a = Primitive.fit(_demos(), seed=5).generalize(np.eye(4))
    b = Primitive.fit(_demos(), seed=5).generalize(np.eye(4))
    assert np.array_equal(a.poses, b.poses)


def test_euler_is_paper_eq15() -> None:
    R = Rotation.from_euler("ZYX", [0.3, -0.2, 0.1]).as_matrix()  # phi, theta, psi
    T = np.eye(4)
    T[:3, :3] = R
    ang = euler_xyz(T[None])
    assert np.allclose(ang[0], [np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


@pytest.mark.parametrize(
    "demos, match",
    [
        ([], "no demonstrations"),
        ([np.zeros((10, 7))], "must be \\(T, 8\\)"),
        ([np.zeros((1, 8))], "at least 2"),
        ([np.full((10, 8), np.nan)], "NaN"),
        ([np.column_stack([np.zeros(10), np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (10, 1))])], "strictly increasing"),
        ([np.column_stack([np.arange(10.0), np.zeros((10, 7))])], "zero quaternion"),
    ],
)
def test_rejects_bad_demonstrations(demos, match) -> None:
    with pytest.raises(InputError, match=match):
        Primitive.fit(demos)


def test_rejects_bad_part_pose_and_missing_files(tmp_path) -> None:
    prim = Primitive.fit(_demos(3))
    with pytest.raises(InputError, match="4x4"):
        prim.generalize(np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InputError, match="rotation"):
        prim.generalize(bad)
    with pytest.raises(InputError, match="missing"):
        Primitive.load(tmp_path / "nothing")
    prim.save(tmp_path / "p")
    (tmp_path / "p" / "primitive.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        Primitive.load(tmp_path / "p")


def test_hammering_is_tight_in_position_and_loose_in_rotation_at_the_end() -> None:
    from perception.sim.teacher import TeachGeometry, teach

    g = TeachGeometry()
    prim = Primitive.fit(teach("hammering", n_demos=8, seed=0, geometry=g), action="hammering")
    traj = prim.generalize(np.eye(4))
    std = traj.position_std
    assert np.all(std[-1] < 0.002)  # within 2 mm of the head's top face centre
    assert np.all(std[-1] < 0.1 * std[0])  # ten times tighter than at the start
    assert np.linalg.norm(traj.positions[-1] - [0.0, 0.0, g.bolt_head_top]) < 0.002
    rot_std = np.sqrt(np.diagonal(traj.covariances[-1, 3:, 3:]))
    assert rot_std[2] > np.deg2rad(15)  # any direction about the bolt axis


@pytest.mark.parametrize("action", ["inserting", "wrenching", "aligning", "screwing"])
def test_generalised_end_pose_matches_the_demonstrations(action: str) -> None:
    from perception.sim.teacher import teach

    demos = teach(action, n_demos=8, seed=0)
    traj = Primitive.fit(demos).generalize(np.eye(4))
    ends = np.array([d[-1, 1:4] for d in demos])
    assert np.linalg.norm(traj.positions[-1] - ends.mean(axis=0)) < 0.002
    mean_end = Rotation.from_quat(np.array([d[-1, [5, 6, 7, 4]] for d in demos])).mean()
    err = (mean_end.inv() * Rotation.from_matrix(traj.poses[-1, :3, :3])).magnitude()
    assert np.rad2deg(err) < 3.0
