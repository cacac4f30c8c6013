"""Evaluation cases built from real scans: labelled objects of organized Kinect scenes and the
partial-view registration protocol.

A labelled scene is a PCD file with a per-point ground-truth `label` field in the mOSD
convention (0: no depth, 1-9: the supporting table, 10*k..10*k+9: the parts of object k).
The registration protocol makes a target from a real scan as the model: the scan cut by a
random plane to a share of its points, Gaussian noise of a share of the model's size, extra
points uniform in the target's bounding box, under a random rotation and a translation of up
to one model size. Nothing here is needed by the product's commands: benchmarks and tests use
it on the reference data.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from domains.errors import CloudError
from domains.se3 import rotation_angle
from perception.io import read_pcd_fields

#: Share of the model's points the cut keeps.
KEEP = 0.55
#: Gaussian noise (sigma) as a share of the model's size (bounding-box diagonal).
NOISE = 0.004
#: Extra points uniform in the target's bounding box, as a share of its points.
OUTLIERS = 0.10
#: Success: rotation error below this (deg) and translation error below this share of the size.
MAX_ROTATION_DEG = 2.0
MAX_TRANSLATION = 0.02


@dataclass(frozen=True)
class LabelledObject:
    """The points of one ground-truth object of a labelled scene."""

    scene: str
    #: Object number (the mOSD label divided by 10: its parts merged).
    label: int
    #: (N, 6) xyz (m) and rgb in [0, 1].
    points: np.ndarray


@dataclass(frozen=True)
class LabelledScene:
    """A labelled scene's finite points and, per point, its object number (0: the table)."""

    name: str
    #: (N, 6) xyz (m) and rgb in [0, 1].
    points: np.ndarray
    #: (N,) object number per point (label // 10; 0 for the table).
    objects: np.ndarray

    def object(self, label: int) -> LabelledObject:
        """The points of object `label`."""
        return LabelledObject(self.name, label, self.points[self.objects == label])

    @property
    def labels(self) -> list[int]:
        """The object numbers present (the table excluded)."""
        return [int(k) for k in np.unique(self.objects) if k > 0]


def read_labelled(path: str | os.PathLike[str]) -> LabelledScene:
    """A labelled scene from a PCD file with `label`, x y z and rgb/rgba fields."""
    p = Path(path)
    cols, _, _ = read_pcd_fields(p)
    if "label" not in cols:
        raise CloudError(f"{p}: PCD has no 'label' field")
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)
    packed = cols.get("rgb", cols.get("rgba"))
    if packed is None:
        rgb = np.full_like(xyz, 0.5)
    else:
        u = packed.view(np.uint32) if packed.dtype.kind == "f" else packed.astype(np.uint32)
        rgb = np.stack([(u >> 16) & 255, (u >> 8) & 255, u & 255], axis=1) / 255.0
    ok = np.isfinite(xyz).all(axis=1)
    label = cols["label"].astype(np.int64)
    objects = np.where(label >= 10, label // 10, 0)
    return LabelledScene(p.stem, np.hstack([xyz, rgb])[ok], objects[ok])


def size(points: np.ndarray) -> float:
    """A cloud's size (m): its bounding-box diagonal."""
    xyz = points[:, :3]
    return float(np.linalg.norm(xyz.max(axis=0) - xyz.min(axis=0)))


@dataclass(frozen=True)
class PartialCase:
    """A registration case: `model` onto `target`; `truth` maps model points into the target."""

    name: str
    seed: int
    model: np.ndarray
    target: np.ndarray
    truth: np.ndarray


def partial_view(model: np.ndarray, seed: int, name: str = "") -> PartialCase:
    """The protocol's target for a real scan `model` ((N,3) or (N,6)), for one seed."""
    rng = np.random.default_rng(seed)
    xyz = model[:, :3]
    s = size(model)
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    h = xyz @ normal
    kept = model[h <= np.quantile(h, KEEP)].copy()
    kept[:, :3] += rng.normal(scale=NOISE * s, size=(len(kept), 3))
    lo, hi = kept[:, :3].min(axis=0), kept[:, :3].max(axis=0)
    extra = np.empty((int(round(OUTLIERS * len(kept))), model.shape[1]))
    extra[:, :3] = rng.uniform(lo, hi, size=(len(extra), 3))
    if model.shape[1] > 3:
        extra[:, 3:] = rng.uniform(0.0, 1.0, size=(len(extra), model.shape[1] - 3))
    target = np.vstack([kept, extra])
    truth = np.eye(4)
    truth[:3, :3] = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    direction = rng.normal(size=3)
    truth[:3, 3] = direction / np.linalg.norm(direction) * rng.uniform(0.0, s)
    target[:, :3] = target[:, :3] @ truth[:3, :3].T + truth[:3, 3]
    return PartialCase(name, seed, model, target[rng.permutation(len(target))], truth)


def pose_errors(transform: np.ndarray, case: PartialCase) -> tuple[float, float]:
    """(rotation error in deg, translation error as a share of the model's size) of a result:
    the translation error is where the model's centroid lands."""
    c = case.model[:, :3].mean(axis=0)
    got = transform[:3, :3] @ c + transform[:3, 3]
    want = case.truth[:3, :3] @ c + case.truth[:3, 3]
    err_r = math.degrees(rotation_angle(transform[:3, :3].T @ case.truth[:3, :3]))
    return err_r, float(np.linalg.norm(got - want)) / size(case.model)


def success(transform: np.ndarray, case: PartialCase) -> bool:
    """Whether a result meets the protocol's tolerances."""
    err_r, err_t = pose_errors(transform, case)
    return err_r < MAX_ROTATION_DEG and err_t < MAX_TRANSLATION and math.isfinite(err_r)


def noise_clouds(seed: int = 0) -> dict[str, np.ndarray]:
    """Scenes that hold no object, in a camera frame (z forward, 0.5-1 m away): uniform noise
    cubes 5 cm and 30 cm wide, a noisy plane (a 40 cm square, 3 mm noise) and a noise cube
    with a third of its rows NaN. Each (N, 3); the NaN cloud keeps its NaN rows."""
    rng = np.random.default_rng(seed)
    centre = np.array([0.0, 0.0, 0.7])

    def cube(width: float, n: int) -> np.ndarray:
        return centre + rng.uniform(-width / 2, width / 2, size=(n, 3))

    uv = rng.uniform(-0.2, 0.2, size=(40000, 2))
    tilt = Rotation.from_euler("x", -50.0, degrees=True).as_matrix()
    plane = np.column_stack([uv, rng.normal(scale=0.003, size=len(uv))]) @ tilt.T + centre
    holed = cube(0.1, 15000)
    holed[rng.random(len(holed)) < 1 / 3] = np.nan
    return {
        "noise cube 5 cm": cube(0.05, 20000),
        "noise cube 30 cm": cube(0.3, 60000),
        "noisy plane": plane,
        "noise with NaNs": holed,
    }


#: Objects of the mOSD learning scenes that are one and the same physical object, as
#: "scene:object" (object = the label divided by 10), read off the scenes' colour images.
MOSD_SAME_OBJECTS: dict[str, tuple[str, ...]] = {
    "biscuit tin": ("learn33:2", "learn34:2", "learn35:3", "learn36:2"),
    "yellow pot": ("learn33:3", "learn34:3", "learn35:2", "learn36:4"),
    "white bowl": ("learn33:4", "learn34:4", "learn35:4", "learn36:3"),
    "biscuit box": ("learn17:3", "learn18:2"),
    "yellow box": ("learn17:2", "learn18:3"),
    "muesli box": ("learn25:3", "learn26:2"),
    "red box": ("learn0:2", "learn1:2"),
    "cereal box": ("learn2:3", "learn27:2"),
}
#: Box-like objects standing among others (scene, object): each, moved away, is a template
#: to find back in its own scene, where its pose is known.
MOSD_BOXES: tuple[tuple[str, int], ...] = (("learn0", 3), ("learn1", 2), ("learn2", 2), ("learn25", 2))
#: Fewest points an mOSD object needs to be a registration model.
MIN_MODEL_POINTS = 3000


def mosd_scenes(folder: str | os.PathLike[str]) -> dict[str, LabelledScene]:
    """Every labelled scene `learn*.pcd` of an mOSD folder, by name, in name order."""
    paths = sorted(Path(folder).glob("learn*.pcd"), key=lambda p: (len(p.stem), p.stem))
    return {p.stem: read_labelled(p) for p in paths}


def registration_models(scenes: dict[str, LabelledScene]) -> list[tuple[str, np.ndarray]]:
    """("scene:object", (N, 6) points) of every object with at least MIN_MODEL_POINTS points."""
    out = []
    for name, scene in scenes.items():
        for label in scene.labels:
            pts = scene.object(label).points
            if len(pts) >= MIN_MODEL_POINTS:
                out.append((f"{name}:{label}", pts))
    return out


def registration_cases(models: list[tuple[str, np.ndarray]], n: int, start: int = 0) -> list[PartialCase]:
    """n protocol cases cycling over the models; case k has seed k."""
    return [partial_view(models[k % len(models)][1], k, models[k % len(models)][0]) for k in range(start, start + n)]


def box_case(scene: LabelledScene, label: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(template, truth): the object's points moved by a seeded random pose (up to 0.5 m), and
    the pose that maps the template back onto the scene."""
    rng = np.random.default_rng(seed)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    pose[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    tpl = scene.object(label).points.copy()
    tpl[:, :3] = tpl[:, :3] @ pose[:3, :3].T + pose[:3, 3]
    return tpl, np.linalg.inv(pose)
