"""Robot-agnostic helpers on compiled MuJoCo robot models: velocity limits, URDF export.

The URDF export lets Pinocchio read the very model MuJoCo simulates: bodies -> links,
hinges/slides -> revolute/prismatic joints, jointless bodies and sites -> fixed joints. (Pinocchio
4.1's own ``buildModelFromMJCF`` drops the offset of jointless bodies nested in a chain, e.g.
Baxter's hand, 0.11355 m, so it is not used.)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin


def velocity_limits(m: mujoco.MjModel) -> dict[str, float]:
    """Joint name -> maximum speed (rad/s or m/s) from the model's ``max_velocity/<joint>`` custom numerics."""
    out: dict[str, float] = {}
    for i in range(m.nnumeric):
        name = m.numeric(i).name
        if name.startswith("max_velocity/"):
            out[name.split("/", 1)[1]] = float(np.asarray(m.numeric(i).data)[0])
    return out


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
            kind = {
                int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
                int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic",
            }[int(m.jnt_type[j])]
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
