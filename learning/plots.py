"""Figures like the paper's Figs. 22 and 23: demos, GMM Gaussians, GMR mean with variance band.

Position is shown in mm, orientation as the Eq. 15 angles (roll psi, pitch theta, yaw phi) in
degrees; the Gaussians and the variance live in the rotation-vector space of the encoding and
are mapped to Euler angles through the numerical Jacobian of that map (display only).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from domains.files import write_atomic
from learning.primitives import Primitive, euler_xyz

FloatArray = NDArray[np.float64]

_POS_LABELS = ("x (mm)", "y (mm)", "z (mm)")
_ROT_LABELS = ("roll ψ (deg)", "pitch θ (deg)", "yaw φ (deg)")


def _euler_of_v(q_ref: FloatArray, v: FloatArray) -> FloatArray:
    """Eq. 15 angles (n, 3) rad of R_ref Exp(v) for rotation vectors v (n, 3)."""
    ref = Rotation.from_quat(q_ref[[1, 2, 3, 0]])
    return np.asarray((ref * Rotation.from_rotvec(v)).as_euler("xyz"))


def _euler_jacobian(q_ref: FloatArray, v: FloatArray, eps: float = 1e-6) -> FloatArray:
    """d euler / d v (n, 3, 3) by central differences."""
    J = np.empty((v.shape[0], 3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        diff = _euler_of_v(q_ref, v + d) - _euler_of_v(q_ref, v - d)
        J[:, :, j] = (diff + np.pi) % (2 * np.pi) - np.pi
    return J / (2 * eps)


def _ellipse(ax: object, mean: FloatArray, cov: FloatArray, **kw: object) -> None:
    """A 2-sigma ellipse of a 2-D Gaussian on ``ax``."""
    w, V = np.linalg.eigh(cov)
    w = np.clip(w, 1e-18, None)
    angle = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])))
    e = Ellipse(xy=(float(mean[0]), float(mean[1])), width=4 * np.sqrt(w[1]), height=4 * np.sqrt(w[0]),
                angle=angle, **kw)  # type: ignore[arg-type]
    ax.add_patch(e)  # type: ignore[attr-defined]


def _figure(
    title: str,
    labels: tuple[str, ...],
    t: FloatArray,
    demo_vals: FloatArray,
    gauss: list[tuple[FloatArray, FloatArray]],
    mean: FloatArray,
    std: FloatArray,
) -> Figure:
    """3x3 grid: rows = dimensions; columns = demos, Gaussians, generalised mean +- 2 sigma."""
    fig = Figure(figsize=(11, 8), dpi=100)
    axes = fig.subplots(3, 3, sharex=True)
    for i, label in enumerate(labels):
        a0, a1, a2 = axes[i]
        for d in demo_vals:
            a0.plot(t, d[:, i], lw=0.8, alpha=0.8)
        for d in demo_vals:
            a1.plot(t, d[:, i], color="0.8", lw=0.6)
        for m, c in gauss:
            _ellipse(a1, np.array([m[0], m[1 + i]]), c[np.ix_([0, 1 + i], [0, 1 + i])],
                     facecolor="tab:blue", edgecolor="navy", alpha=0.35)
            a1.plot([m[0]], [m[1 + i]], "+", color="navy")
        a2.fill_between(t, mean[:, i] - 2 * std[:, i], mean[:, i] + 2 * std[:, i], color="tab:red", alpha=0.25,
                        label="±2σ")
        a2.plot(t, mean[:, i], color="tab:red", lw=1.5, label="GMR mean")
        a0.set_ylabel(label)
        lo = min(demo_vals[:, :, i].min(), (mean[:, i] - 2 * std[:, i]).min())
        hi = max(demo_vals[:, :, i].max(), (mean[:, i] + 2 * std[:, i]).max())
        pad = 0.05 * (hi - lo) + 1e-9
        for ax in (a0, a1, a2):
            ax.set_ylim(lo - pad, hi + pad)
            ax.grid(alpha=0.3)
    axes[0, 0].set_title("demonstrations")
    axes[0, 1].set_title("GMM (2σ)")
    axes[0, 2].set_title("GMR")
    axes[0, 2].legend(loc="best", fontsize=8)
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return write_atomic(path, buf.getvalue())


def plot_primitive(prim: Primitive, out_dir: str | os.PathLike[str], *, stem: str | None = None) -> list[Path]:
    """Write ``<stem>_position.png`` (Fig. 22) and ``<stem>_orientation.png`` (Fig. 23); returns paths."""
    out = Path(out_dir)
    name = stem or prim.action or "primitive"
    t, mean, cov = prim.regress()
    demos = prim.demos  # (M, n, 8), time column on the common axis
    # position, mm
    g_pos = [(np.r_[m[0], m[1:4] * 1e3], _scale(c[:4, :4], np.r_[1.0, 1e3, 1e3, 1e3]))
             for m, c in zip(prim.mixture.means, prim.mixture.covariances, strict=True)]
    pos_std = np.sqrt(np.clip(np.diagonal(cov[:, :3, :3], axis1=1, axis2=2), 0, None))
    fig_p = _figure(f"{name}: gripper position in the part frame", _POS_LABELS, t, demos[:, :, 1:4] * 1e3,
                    g_pos, mean[:, :3] * 1e3, pos_std * 1e3)
    # orientation, deg (Eq. 15), variance through the Jacobian of the Euler map
    demo_e = np.stack([np.rad2deg(euler_xyz(d[:, 4:8])) for d in demos])
    mean_e = np.rad2deg(np.unwrap(_euler_of_v(prim.q_ref, mean[:, 3:6]), axis=0))
    J = _euler_jacobian(prim.q_ref, mean[:, 3:6])
    cov_e = J @ cov[:, 3:6, 3:6] @ np.transpose(J, (0, 2, 1))
    rot_std = np.rad2deg(np.sqrt(np.clip(np.diagonal(cov_e, axis1=1, axis2=2), 0, None)))
    # keep every curve on the same 360-degree branch as the GMR mean
    demo_e = demo_e - 360.0 * np.round((demo_e - mean_e[None]) / 360.0)
    g_rot = []
    for m, c in zip(prim.mixture.means, prim.mixture.covariances, strict=True):
        Jk = _euler_jacobian(prim.q_ref, m[None, 4:7])[0]
        A = np.zeros((4, 4))
        A[0, 0] = 1.0
        A[1:, 1:] = np.rad2deg(1.0) * Jk
        c4 = c[np.ix_([0, 4, 5, 6], [0, 4, 5, 6])]
        e = np.rad2deg(_euler_of_v(prim.q_ref, m[None, 4:7])[0])
        k = int(np.argmin(np.abs(t - m[0])))
        e = e - 360.0 * np.round((e - mean_e[k]) / 360.0)
        g_rot.append((np.r_[m[0], e], A @ c4 @ A.T))
    fig_r = _figure(f"{name}: gripper orientation in the part frame", _ROT_LABELS, t, demo_e, g_rot, mean_e, rot_std)
    return [_save(fig_p, out / f"{name}_position.png"), _save(fig_r, out / f"{name}_orientation.png")]


def _scale(c: FloatArray, s: FloatArray) -> FloatArray:
    return np.asarray(c * np.outer(s, s))
