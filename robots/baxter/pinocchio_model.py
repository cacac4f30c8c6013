"""Pinocchio loaders for Baxter, built from the same MJCF as the MuJoCo model.

The compiled MuJoCo model is written out as a URDF string (bodies -> links, hinges/slides ->
revolute/prismatic joints, jointless bodies and sites -> fixed joints) and read by Pinocchio's
URDF parser. Pinocchio 4.1's own ``buildModelFromMJCF`` drops the offset of jointless bodies
nested in a chain (the hand: 0.11355 m), so it is not used.

Pinocchio turns bodies, sites and fixed joints into frames. Rethink's URDF names a fixed joint
like its child link (``left_hand``), which gives two frames of one name and makes
``pin.buildReducedModel`` fail ("Several frames match the filter"); ``unique_frame_names``
renames the duplicates (our MJCF has none, but reference URDFs do).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from robots.baxter import MJCF_PATH, load
from robots.baxter.mujoco_model import velocity_limits


def unique_frame_names(model: pin.Model) -> pin.Model:
    """Rename repeated frame names in place: the body/site frame keeps the name, the others get ``_<type>``."""
    counts = Counter(f.name for f in model.frames)
    for i, frame in enumerate(model.frames):
        if counts[frame.name] > 1 and frame.type not in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            renamed = model.frames[i]
            renamed.name = f"{frame.name}_{str(frame.type).rsplit('.', 1)[-1].lower()}"
            model.frames[i] = renamed
    return model


def from_urdf(path: Path) -> pin.Model:
    """A Pinocchio model of a URDF file with unique frame names (for comparisons against reference files)."""
    return unique_frame_names(pin.buildModelFromUrdf(str(path)))


def _n(x: float) -> str:
    return repr(float(x))


def _origin(pos: np.ndarray, quat: np.ndarray) -> str:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    rpy = pin.rpy.matrixToRpy(mat.reshape(3, 3))
    return f'<origin xyz="{_n(pos[0])} {_n(pos[1])} {_n(pos[2])}" rpy="{_n(rpy[0])} {_n(rpy[1])} {_n(rpy[2])}"/>'


def urdf_from_mujoco(m: mujoco.MjModel) -> str:
    """A URDF string of every body, joint and site of a compiled MuJoCo tree (joints at body origins)."""
    vel = velocity_limits(m)
    lines = ['<robot name="baxter">', '  <link name="world"/>']
    for b in range(1, m.nbody):
        name, parent = m.body(b).name, m.body(m.body_parentid[b]).name or "world"
        lines.append(f'  <link name="{name}">')
        if m.body_mass[b] > 0:
            inertia = m.body_inertia[b]
            lines += [
                "    <inertial>",
                f"      {_origin(m.body_ipos[b], m.body_iquat[b])}",
                f'      <mass value="{_n(m.body_mass[b])}"/>',
                f'      <inertia ixx="{_n(inertia[0])}" iyy="{_n(inertia[1])}" izz="{_n(inertia[2])}" ixy="0" ixz="0" iyz="0"/>',
                "    </inertial>",
            ]
        lines.append("  </link>")
        if m.body_jntnum[b] > 1:
            raise ValueError(f"body {name!r} has {m.body_jntnum[b]} joints; one is supported")
        if m.body_jntnum[b] == 0:
            lines.append(f'  <joint name="{name}_joint" type="fixed">')
        else:
            j = m.body_jntadr[b]
            if np.linalg.norm(m.jnt_pos[j]) > 1e-12:
                raise ValueError(f"joint {m.joint(j).name!r} is not at its body origin")
            kind = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}[int(m.jnt_type[j])]
            jname = m.joint(j).name
            aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, jname)
            effort = float(np.abs(m.actuator_forcerange[aid]).max()) if aid >= 0 else 1e3
            lo, hi = m.jnt_range[j]
            ax = m.jnt_axis[j]
            lines += [
                f'  <joint name="{jname}" type="{kind}">',
                f'    <axis xyz="{_n(ax[0])} {_n(ax[1])} {_n(ax[2])}"/>',
                f'    <limit lower="{_n(lo)}" upper="{_n(hi)}" effort="{_n(effort)}" velocity="{_n(vel.get(jname, 1e3))}"/>',
            ]
        lines += [
            f"    {_origin(m.body_pos[b], m.body_quat[b])}",
            f'    <parent link="{parent}"/>',
            f'    <child link="{name}"/>',
            "  </joint>",
        ]
    for s in range(m.nsite):
        name, body = m.site(s).name, m.body(m.site_bodyid[s]).name
        lines += [
            f'  <link name="{name}"/>',
            f'  <joint name="{name}_site" type="fixed">',
            f"    {_origin(m.site_pos[s], m.site_quat[s])}",
            f'    <parent link="{body}"/>',
            f'    <child link="{name}"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def model() -> pin.Model:
    """The full Pinocchio model of Baxter (both arms, head, fingers) with URDF velocity and effort limits."""
    mjm = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    return unique_frame_names(pin.buildModelFromXML(urdf_from_mujoco(mjm)))


def arm_model(arm: str) -> pin.Model:
    """The 7-DoF model of one arm ("left" or "right"): every other joint locked at the home pose."""
    robot = load()
    if arm not in robot.arms:
        raise KeyError(f"unknown arm {arm!r}; known: {', '.join(robot.arms)}")
    full = model()
    keep = set(robot.arms[arm].joints)
    home = robot.home()
    q_ref = pin.neutral(full)
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in home:
            q_ref[full.joints[jid].idx_q] = home[name]
    lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in keep]
    reduced = pin.buildReducedModel(full, lock, q_ref)
    if tuple(reduced.names[1:]) != robot.arms[arm].joints:
        raise RuntimeError(f"reduced model joint order {tuple(reduced.names[1:])} != {robot.arms[arm].joints}")
    return reduced
