"""MuJoCo, Pinocchio and Rethink's reference URDF agree on Baxter's gripper poses."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import robots
from robots.baxter import mujoco_model, pinocchio_model

N_CONFIGS = 200
TOL_POS = 1e-3  # m
TOL_ROT = np.deg2rad(0.1)  # rad


def _random_arm_configs(rng: np.random.Generator, m: mujoco.MjModel) -> list[dict[str, float]]:
    robot = robots.load("baxter")
    names = [j for arm in robot.arms.values() for j in arm.joints]
    lo = np.array([m.jnt_range[m.joint(j).id][0] for j in names])
    hi = np.array([m.jnt_range[m.joint(j).id][1] for j in names])
    return [dict(zip(names, rng.uniform(lo, hi), strict=True)) for _ in range(N_CONFIGS)]


def _mujoco_site_poses(m: mujoco.MjModel, q: dict[str, float]) -> dict[str, np.ndarray]:
    d = mujoco.MjData(m)
    mujoco_model.set_joints(m, d, q, ctrl=False)
    mujoco.mj_kinematics(m, d)
    out = {}
    for site in ("left_gripper", "right_gripper"):
        T = np.eye(4)
        T[:3, :3] = d.site(site).xmat.reshape(3, 3)
        T[:3, 3] = d.site(site).xpos
        out[site] = T
    return out


def _pinocchio_frame_poses(
    model: pin.Model, q: dict[str, float], frames: tuple[str, ...]
) -> dict[str, np.ndarray]:
    data = model.createData()
    qv = pin.neutral(model)
    for jid in range(1, model.njoints):
        if model.names[jid] in q:
            qv[model.joints[jid].idx_q] = q[model.names[jid]]
    pin.framesForwardKinematics(model, data, qv)
    return {f: data.oMf[model.getFrameId(f)].homogeneous for f in frames}


def _assert_close(T_a: np.ndarray, T_b: np.ndarray) -> None:
    assert np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) < TOL_POS
    cos = (np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1.0) / 2.0
    assert np.arccos(np.clip(cos, -1.0, 1.0)) < TOL_ROT


def test_mujoco_and_pinocchio_gripper_poses_agree() -> None:
    m = mujoco_model.model(scene=False)
    pmodel = pinocchio_model.model()
    for q in _random_arm_configs(np.random.default_rng(0), m):
        mj = _mujoco_site_poses(m, q)
        pn = _pinocchio_frame_poses(pmodel, q, ("left_gripper", "right_gripper"))
        for site in mj:
            _assert_close(mj[site], pn[site])


def test_reduced_arm_models_match_the_full_model() -> None:
    m = mujoco_model.model(scene=False)
    full = pinocchio_model.model()
    arms = {side: pinocchio_model.arm_model(side) for side in ("left", "right")}
    for q in _random_arm_configs(np.random.default_rng(1), m)[:50]:
        ref = _pinocchio_frame_poses(full, q, ("left_gripper", "right_gripper"))
        for side, arm in arms.items():
            got = _pinocchio_frame_poses(arm, q, (f"{side}_gripper",))
            np.testing.assert_allclose(got[f"{side}_gripper"], ref[f"{side}_gripper"], atol=1e-12)


def test_model_matches_rethink_reference_urdf(reference_dir: Path) -> None:
    urdf = reference_dir / "baxter" / "baxter.urdf"
    if not urdf.is_file():
        pytest.skip(f"{urdf} not found")
    reference = pinocchio_model.from_urdf(urdf)
    m = mujoco_model.model(scene=False)
    for q in _random_arm_configs(np.random.default_rng(2), m):
        mj = _mujoco_site_poses(m, q)
        ref = _pinocchio_frame_poses(reference, q, ("left_gripper", "right_gripper"))
        for site in mj:
            _assert_close(mj[site], ref[site])


def test_reference_urdf_duplicate_frames_are_renamed_for_reduced_models(
    reference_dir: Path,
) -> None:
    urdf = reference_dir / "baxter" / "baxter.urdf"
    if not urdf.is_file():
        pytest.skip(f"{urdf} not found")
    reference = pinocchio_model.from_urdf(urdf)
    lock = [j for j in range(1, reference.njoints) if not reference.names[j].startswith("left_")]
    reduced = pin.buildReducedModel(reference, lock, pin.neutral(reference))
    assert reduced.nq == 7
    assert reduced.existFrame("left_hand")
