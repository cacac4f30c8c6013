"""Recognition scenes on the simulated rig (Table 1 protocol) with ground truth.

Three kinds, each seeded: ``single`` (one object, random pose and viewpoint), ``occlusion``
(minor occlusion, 5-35 % of the object's pixels, by another part in front of it) and
``clutter`` (the object among other catalogue objects and look-alike distractors, e.g. red
blocks next to the red board). Objects stand on the desk in their catalogue orientation with
a random yaw; the camera looks down 35-55 degrees from 0.6-0.8 m at a random azimuth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from domains.catalogue import Catalogue, ObjectSpec
from domains.errors import InputError
from perception.meshes import mesh_bounds, object_mesh, resting_pose
from perception.sim.camera import Body, RGBDCamera, RGBDFrame, look_at
from perception.sim.turntable import rot_z

KINDS = ("single", "occlusion", "clutter")
DESK_COLOR = (0.62, 0.50, 0.36)


def _block(size: Sequence[float], color: Sequence[float]) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(width=size[0], height=size[1], depth=size[2])
    m.translate((-size[0] / 2.0, -size[1] / 2.0, 0.0))
    m.paint_uniform_color(color)
    return m


#: Look-alike distractors (name -> mesh standing on z = 0): same red as the board, other shapes.
DISTRACTORS: dict[str, Callable[[], o3d.geometry.TriangleMesh]] = {
    "red-block": lambda: _block((0.10, 0.06, 0.045), (0.78, 0.10, 0.10)),
    "red-cube": lambda: _block((0.045, 0.045, 0.045), (0.80, 0.12, 0.10)),
    "red-plank": lambda: _block((0.16, 0.04, 0.02), (0.75, 0.12, 0.12)),
    "yellow-block": lambda: _block((0.02, 0.02, 0.05), (0.95, 0.78, 0.10)),
}


@dataclass(frozen=True)
class Placed:
    """One object in a scene: its id (catalogue id or distractor name) and T_cam_obj (4x4, m)."""

    name: str
    T_cam_obj: np.ndarray
    distractor: bool = False
    visible_px: int = 0


@dataclass(frozen=True)
class Scene:
    """A rendered scene: organized cloud (H,W,6) in the camera frame plus ground truth."""

    kind: str
    target: str
    cloud: np.ndarray
    frame: RGBDFrame
    objects: tuple[Placed, ...]
    T_cam_desk: np.ndarray  # the support (desk top) frame in the camera frame
    occlusion: float = 0.0  # share of the target's pixels hidden by other objects

    @property
    def truth(self) -> dict[str, object]:
        """JSON-able ground truth: ids and T_cam_obj of every catalogue object (not distractors)."""
        return {
            "kind": self.kind, "target": self.target, "occlusion": self.occlusion,
            "objects": [{"id": p.name, "T_cam_obj": p.T_cam_obj.tolist(), "visible_px": p.visible_px}
                        for p in self.objects if not p.distractor],
            "distractors": [p.name for p in self.objects if p.distractor],
        }


def _footprint(mesh: o3d.geometry.TriangleMesh) -> float:
    v = np.asarray(mesh.vertices)
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def _random_camera(rng: np.random.Generator) -> np.ndarray:
    el = np.deg2rad(rng.uniform(35.0, 55.0))
    az = rng.uniform(0.0, 2.0 * np.pi)
    dist = rng.uniform(0.6, 0.8)
    eye = dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return look_at(eye, (0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0))


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    T = rot_z(yaw)
    T[:2, 3] = (x, y)
    return T


def _desk() -> Body:
    m = _block((4.0, 4.0, 0.02), DESK_COLOR)
    m.translate((0.0, 0.0, -0.02))
    return Body(m, name="desk")


def _spec_body(spec: ObjectSpec, T_desk_place: np.ndarray) -> tuple[Body, np.ndarray, float]:
    """Body standing on the desk; returns (body, T_desk_obj, footprint radius)."""
    rest = resting_pose(spec, mesh_bounds(spec))
    mesh = object_mesh(spec)
    T_desk_obj = T_desk_place @ rest
    shiny = 0.3 if spec.kind == "tool" else 0.0  # metal parts of tools glint
    placed = o3d.geometry.TriangleMesh(mesh)
    placed.transform(rest)
    return Body(mesh, T_desk_obj, spec.id, shiny), T_desk_obj, _footprint(placed)


def make_scene(
    catalogue: Catalogue, target: str, kind: str = "single", *, seed: int = 0,
    camera: RGBDCamera | None = None, n_clutter: int = 4,
) -> Scene:
    """A seeded scene of ``kind`` (single | occlusion | clutter) around catalogue object ``target``."""
    if kind not in KINDS:
        raise InputError(f"unknown scene kind '{kind}'; known: {', '.join(KINDS)}")
    spec = catalogue.get(target)
    cam = camera or RGBDCamera()
    rng = np.random.default_rng(seed)
    T_world_cam = _random_camera(rng)
    x0, y0 = rng.uniform(-0.03, 0.03, 2)
    body, T_desk_obj, r0 = _spec_body(spec, _pose(float(x0), float(y0), float(rng.uniform(0, 2 * np.pi))))
    bodies: list[Body] = [body]
    names: list[tuple[str, bool]] = [(target, False)]
    occ = 0.0
    if kind == "occlusion":
        bodies, names, occ = _add_occluder(catalogue, target, bodies, names, r0, T_world_cam, cam, rng)
    elif kind == "clutter":
        _add_clutter(catalogue, target, bodies, names, r0, rng, n_clutter)
    frame = cam.render([*bodies, _desk()], T_world_cam, seed=int(rng.integers(2**31 - 1)))
    T_cam_world = np.linalg.inv(T_world_cam)
    counts = np.bincount(frame.labels.ravel() + 1, minlength=len(bodies) + 2)[1:]
    placed = tuple(
        Placed(n, T_cam_world @ b.T_world_body, d, int(counts[i])) for i, (b, (n, d)) in enumerate(zip(bodies, names, strict=True))
    )
    return Scene(kind=kind, target=target, cloud=frame.cloud(), frame=frame, objects=placed,
                 T_cam_desk=T_cam_world, occlusion=occ)


def _add_occluder(
    catalogue: Catalogue, target: str, bodies: list[Body], names: list[tuple[str, bool]], r0: float,
    T_world_cam: np.ndarray, cam: RGBDCamera, rng: np.random.Generator,
) -> tuple[list[Body], list[tuple[str, bool]], float]:
    """Put another part between the camera and the target so that 5-35 % of it is hidden."""
    small = cam.scaled(160, 120) if cam.intrinsics.width > 160 else cam
    ideal = RGBDCamera(intrinsics=small.intrinsics, noise=None)
    alone = int((ideal.render(bodies, T_world_cam).labels == 0).sum())
    parts = [s for s in catalogue.parts() if s.id != target] or [s for s in catalogue if s.id != target]
    toward = T_world_cam[:2, 3] / max(np.linalg.norm(T_world_cam[:2, 3]), 1e-9)
    side = np.array([-toward[1], toward[0]])
    best: tuple[float, Body, str] | None = None
    for _ in range(40):
        spec = parts[int(rng.integers(len(parts)))]
        _, _, r1 = _spec_body(spec, np.eye(4))
        along = r0 + r1 + rng.uniform(0.005, 0.03)
        lateral = rng.uniform(-1.0, 1.0) * (r0 + r1)
        xy = along * toward + lateral * side
        occ_body, _, _ = _spec_body(spec, _pose(xy[0], xy[1], rng.uniform(0, 2 * np.pi)))
        seen = int((ideal.render([*bodies, occ_body], T_world_cam).labels == 0).sum())
        frac = 1.0 - seen / max(alone, 1)
        if 0.05 <= frac <= 0.35:
            return [*bodies, occ_body], [*names, (spec.id, False)], frac
        if best is None or abs(frac - 0.2) < abs(best[0] - 0.2):
            best = (frac, occ_body, spec.id)
    assert best is not None
    return [*bodies, best[1]], [*names, (best[2], False)], best[0]


def _add_clutter(
    catalogue: Catalogue, target: str, bodies: list[Body], names: list[tuple[str, bool]], r0: float,
    rng: np.random.Generator, n: int,
) -> None:
    """Place look-alike distractors and other catalogue objects around the target, not touching it."""
    circles = [(np.zeros(2), r0)]
    pool: list[tuple[str, bool]] = [(d, True) for d in DISTRACTORS]
    pool += [(s.id, False) for s in catalogue if s.id != target]
    # look-alikes first: the protocol's point is the red blocks next to the red board
    order = sorted((int(k) for k in rng.permutation(len(pool))), key=lambda k: not pool[k][1])[: max(n, 0)]
    for k in order:
        name, is_distractor = pool[k]
        for _ in range(30):
            yaw = rng.uniform(0, 2 * np.pi)
            if is_distractor:
                mesh = DISTRACTORS[name]()
                r = _footprint(mesh)
            else:
                _, _, r = _spec_body(catalogue.get(name), np.eye(4))
            ang = rng.uniform(0, 2 * np.pi)
            dist = r0 + r + rng.uniform(0.01, 0.08)
            xy = dist * np.array([np.cos(ang), np.sin(ang)])
            if all(np.linalg.norm(xy - c) > rc + r + 0.005 for c, rc in circles) and np.linalg.norm(xy) < 0.35:
                if is_distractor:
                    bodies.append(Body(mesh, _pose(xy[0], xy[1], yaw), name))
                else:
                    bodies.append(_spec_body(catalogue.get(name), _pose(xy[0], xy[1], yaw))[0])
                names.append((name, is_distractor))
                circles.append((xy, r))
                break
