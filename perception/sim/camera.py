"""A Kinect-v1-like RGB-D camera rendered by ray casting (open3d RaycastingScene, no OpenGL).

Depth error model after Khoshelham & Elberink (2012): the sensor measures disparity
d = f_ir * b / z; Gaussian disparity noise and 1/8-pixel disparity quantisation give a depth
error whose std grows with z^2 (about 1.5 mm at 0.7 m). Depth is missing at depth edges, at
grazing incidence, on dark and on shiny surfaces, and outside the working range. Colour is
the vertex colour shaded by a head light, with Gaussian noise, as 8-bit.
Frames follow OpenCV: x right, y down, z forward; ``T_world_cam`` maps camera into world.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import open3d as o3d
from numpy.typing import ArrayLike
from scipy import ndimage

from domains.errors import InputError
from perception.clouds import Intrinsics, depth_to_cloud, transform_points

#: The Kinect v1 colour/depth intrinsics at 640x480 (Kinect calibrations give f ~ 525 px).
KINECT_V1 = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480, depth_scale=1000.0)


@dataclass(frozen=True)
class DepthErrorModel:
    """Error model of a structured-light depth sensor; lengths in metres, disparity in pixels."""

    focal_ir_px: float = 580.0  # IR camera focal length
    baseline_m: float = 0.075  # projector-camera baseline
    sigma_disparity_px: float = 0.128  # with the 1/8 px quantisation: std(z) ~ 1.5 mm at 0.7 m
    disparity_step_px: float = 0.125  # Kinect disparity has 1/8 px sub-pixel resolution
    min_range_m: float = 0.4
    max_range_m: float = 4.0
    edge_jump_m: float = 0.015  # a neighbour this much farther/closer makes a depth edge
    edge_dropout: float = 0.6  # probability that an edge pixel has no depth
    grazing_deg: float = 78.0  # no return beyond this incidence angle
    dark_luminance: float = 0.06  # surfaces darker than this lose depth...
    dark_dropout: float = 0.7  # ...with up to this probability
    shiny_dropout: float = 0.5  # a fully shiny surface seen head-on loses depth this often
    color_sigma: float = 0.012  # colour noise std (fraction of full scale)
    # the IR projector sits beside the IR camera (Kinect v1: 7.5 cm along -x of the depth
    # camera): surfaces it cannot light have no depth, a band a few pixels wide beside every
    # occluding edge. Off by default: the random edge dropout above stands in for it.
    projector_shadow: bool = False

    def depth_std(self, z: np.ndarray | float) -> np.ndarray:
        """Std of the depth error (m) at depth ``z`` (m), quantisation included."""
        fb = self.focal_ir_px * self.baseline_m
        sd = np.hypot(self.sigma_disparity_px, self.disparity_step_px / np.sqrt(12.0))
        return np.asarray(z, dtype=np.float64) ** 2 / fb * sd


@dataclass(frozen=True)
class Body:
    """One rigid mesh in the scene: model-frame mesh (metres, vertex colours) placed at T_world_body."""

    mesh: o3d.geometry.TriangleMesh
    T_world_body: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = ""
    shiny: float = 0.0  # 0 matte .. 1 mirror-like (polished metal)


@dataclass(frozen=True)
class RGBDFrame:
    """One rendered frame: depth (H,W) m (NaN = missing), color (H,W,3) uint8, labels (H,W) body index or -1."""

    depth: np.ndarray
    color: np.ndarray
    labels: np.ndarray
    intrinsics: Intrinsics
    T_world_cam: np.ndarray

    def cloud(self) -> np.ndarray:
        """Organized (H,W,6) cloud in the camera frame, NaN where depth is missing."""
        return depth_to_cloud(self.depth, self.intrinsics, self.color)

    def write(self, folder: str | os.PathLike[str]) -> Path:
        """Write the frame as a depth-image folder (depth.png in mm, color.png, intrinsics.json)."""
        from perception.io import write_depth_folder

        return write_depth_folder(folder, self.depth, self.intrinsics, self.color)

    def world_cloud(self) -> np.ndarray:
        """Organized (H,W,6) cloud in the world frame."""
        c = self.cloud()
        xyz = transform_points(c[..., :3].reshape(-1, 3), self.T_world_cam).reshape(c.shape[:2] + (3,))
        return np.concatenate([xyz, c[..., 3:]], axis=-1)


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_cam of a camera at ``eye`` looking at ``target`` (OpenCV axes, image up ~ ``up``)."""
    e, t, u = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = t - e
    if np.linalg.norm(z) < 1e-9:
        raise InputError("look_at: eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, u)
    if np.linalg.norm(x) < 1e-9:  # looking along `up`: pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, e
    return T


def _scene(bodies: Sequence[Body]) -> tuple[o3d.t.geometry.RaycastingScene, np.ndarray, np.ndarray, np.ndarray]:
    """Ray-casting scene + all triangles (vertex indices into one table), vertex colours, first triangle per body."""
    scene = o3d.t.geometry.RaycastingScene()
    tris, cols, first = [], [], [0]
    n_vert = 0
    for body in bodies:
        mesh = o3d.geometry.TriangleMesh(body.mesh)
        mesh.transform(np.asarray(body.T_world_body, dtype=np.float64))
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        tri = np.asarray(mesh.triangles, dtype=np.int64)
        nv = np.asarray(mesh.vertices).shape[0]
        vc = np.asarray(mesh.vertex_colors, dtype=np.float32)
        if vc.shape[0] != nv:
            vc = np.full((nv, 3), 0.6, dtype=np.float32)
        tris.append(tri + n_vert)
        cols.append(vc)
        n_vert += nv
        first.append(first[-1] + tri.shape[0])
    return scene, np.vstack(tris), np.vstack(cols), np.asarray(first[:-1], dtype=np.int64)


@dataclass(frozen=True)
class RGBDCamera:
    """A virtual RGB-D camera; ``noise=None`` renders ideal depth and colour."""

    intrinsics: Intrinsics = KINECT_V1
    noise: DepthErrorModel | None = field(default_factory=DepthErrorModel)
    background: tuple[float, float, float] = (0.35, 0.37, 0.40)

    def scaled(self, width: int, height: int) -> RGBDCamera:
        """The same camera at another resolution (same field of view), e.g. 160x120 for tests."""
        k = self.intrinsics
        sx, sy = width / k.width, height / k.height
        intr = replace(k, fx=k.fx * sx, fy=k.fy * sy, cx=(k.cx + 0.5) * sx - 0.5, cy=(k.cy + 0.5) * sy - 0.5,
                       width=width, height=height)
        return replace(self, intrinsics=intr)

    def render(self, bodies: Sequence[Body], T_world_cam: np.ndarray, *, seed: int = 0) -> RGBDFrame:
        """Ray-cast ``bodies`` from the camera at ``T_world_cam``; all noise drawn from ``seed``."""
        if not bodies:
            raise InputError("render: the scene has no bodies")
        k = self.intrinsics
        T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        scene, tri_all, col_all, first_tri = _scene(bodies)
        # open3d casts pixel u through u + 0.5; OpenCV (and depth_to_cloud) put pixel centres
        # at integer u: shift the principal point by half a pixel so the two agree
        K = k.matrix()
        K[0, 2] += 0.5
        K[1, 2] += 0.5
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor.from_numpy(K), o3d.core.Tensor.from_numpy(np.linalg.inv(T_world_cam)), k.width, k.height
        )
        hit = scene.cast_rays(rays)
        z = hit["t_hit"].numpy()  # ray directions have unit z in the camera: t = depth
        gid = hit["geometry_ids"].numpy().astype(np.int64)
        valid = np.isfinite(z) & (gid != int(o3d.t.geometry.RaycastingScene.INVALID_ID))
        gid = np.where(valid, gid, -1)
        # shading and colour only where a ray hit something (flat index arrays: far fewer ops)
        idx = np.flatnonzero(valid)
        g_hit = gid.ravel()[idx]
        prim = hit["primitive_ids"].numpy().ravel()[idx].astype(np.int64)
        uv = hit["primitive_uvs"].numpy().reshape(-1, 2)[idx]
        normals = hit["primitive_normals"].numpy().reshape(-1, 3)[idx]
        dirs = rays.numpy()[..., 3:6].reshape(-1, 3)[idx]
        cos_flat = np.abs(np.sum(normals * dirs, axis=1)) / np.linalg.norm(dirs, axis=1)
        # one gather over every body's triangles: body g's triangle j is row first_tri[g] + j
        t = tri_all[first_tri[g_hit] + prim]
        u, v = uv[:, 0:1], uv[:, 1:2]
        alb_flat = (1.0 - u - v) * col_all[t[:, 0]] + u * col_all[t[:, 1]] + v * col_all[t[:, 2]]
        shiny_flat = np.asarray([b.shiny for b in bodies], dtype=np.float32)[g_hit]
        n_px = z.size
        albedo = np.empty((n_px, 3), dtype=np.float32)
        albedo[:] = self.background
        albedo[idx] = alb_flat
        albedo = albedo.reshape(z.shape + (3,))
        shiny = np.zeros(n_px, dtype=np.float32)
        shiny[idx] = shiny_flat
        shiny = shiny.reshape(z.shape)
        cos_inc = np.zeros(n_px, dtype=np.float32)
        cos_inc[idx] = cos_flat
        cos_inc = cos_inc.reshape(z.shape)
        shade = np.where(valid, 0.35 + 0.65 * cos_inc, 1.0).astype(np.float32)[..., None]
        color = np.clip(albedo * shade, 0.0, 1.0)
        depth = np.where(valid, z.astype(np.float64), np.nan)

        if self.noise is not None:
            rng = np.random.default_rng(seed)
            if self.noise.projector_shadow:
                valid = valid & ~self._shadowed(scene, rays, z, valid, T_world_cam)
            depth, color = self._apply_noise(rng, depth, color, albedo, shiny, cos_inc, valid)
        labels = np.where(np.isfinite(depth), gid, -1).astype(np.int32)
        color8 = np.clip(color * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return RGBDFrame(depth=depth, color=color8, labels=labels, intrinsics=k, T_world_cam=T_world_cam)

    def _shadowed(
        self, scene: o3d.t.geometry.RaycastingScene, rays: o3d.core.Tensor, z: np.ndarray, valid: np.ndarray,
        T_world_cam: np.ndarray,
    ) -> np.ndarray:
        """(H,W) bool: hit points the projector cannot see (something lies between them)."""
        n = self.noise
        assert n is not None
        r = rays.numpy().reshape(-1, 6)
        idx = np.flatnonzero(valid)
        hit = r[idx, :3] + r[idx, 3:6] * z.ravel()[idx, None]
        proj = (T_world_cam @ np.array([-n.baseline_m, 0.0, 0.0, 1.0]))[:3].astype(np.float32)
        seg = hit - proj
        q = np.hstack([np.broadcast_to(proj, seg.shape), seg]).astype(np.float32)
        # segment parameter t in [0, 1]; stop 2 mm short of the surface so it does not hit itself
        tfar = 1.0 - 0.002 / max(float(np.linalg.norm(seg, axis=1).max()), 1e-6)
        occ = scene.test_occlusions(o3d.core.Tensor.from_numpy(np.ascontiguousarray(q)), tnear=0.0, tfar=tfar).numpy()
        out = np.zeros(z.size, dtype=bool)
        out[idx] = occ.astype(bool)
        return out.reshape(z.shape)

    def _apply_noise(
        self, rng: np.random.Generator, depth: np.ndarray, color: np.ndarray, albedo: np.ndarray,
        shiny: np.ndarray, cos_inc: np.ndarray, valid: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        n = self.noise
        assert n is not None
        shape = depth.shape
        u_edge, u_dark, u_shiny = (rng.random(shape, dtype=np.float32) for _ in range(3))
        disp_noise = rng.normal(0.0, n.sigma_disparity_px, shape)
        col_noise = rng.standard_normal(shape + (3,), dtype=np.float32) * np.float32(n.color_sigma)

        # depth edges: any 3x3 neighbour much nearer/farther, or without a return at all
        filled = np.where(valid, depth, 1e3)
        jump = np.maximum(ndimage.maximum_filter(filled, size=3) - filled, filled - ndimage.minimum_filter(filled, size=3))
        edge = valid & (jump > n.edge_jump_m)
        drop = edge & (u_edge < n.edge_dropout)
        drop |= valid & (cos_inc < np.cos(np.deg2rad(n.grazing_deg)))
        lum = albedo @ np.array([0.299, 0.587, 0.114])
        dark = np.clip(1.0 - lum / n.dark_luminance, 0.0, 1.0) * n.dark_dropout
        drop |= valid & (u_dark < dark)
        drop |= valid & (u_shiny < shiny * n.shiny_dropout * cos_inc**4)  # specular glare near head-on

        fb = n.focal_ir_px * n.baseline_m
        with np.errstate(divide="ignore", invalid="ignore"):
            disp = fb / depth + disp_noise
            disp = np.round(disp / n.disparity_step_px) * n.disparity_step_px
            noisy = fb / disp
        noisy[~valid | drop | (disp <= 0)] = np.nan
        noisy[(noisy < n.min_range_m) | (noisy > n.max_range_m)] = np.nan
        return noisy, np.clip(color + col_noise, 0.0, 1.0)
