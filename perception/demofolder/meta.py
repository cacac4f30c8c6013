"""``meta.json`` of a demonstration folder: frozen dataclasses, their JSON (key order fixed) and checks."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from domains.errors import CloudError, DemoFolderError, DemoVersionError
from perception.demofolder._fields import (
    FloatArray,
    as_list,
    json_object,
    matrix,
    number,
    opt_matrix,
    opt_number,
    opt_str,
    put,
    relative,
)

if TYPE_CHECKING:
    from perception.clouds import Intrinsics

#: The format this package writes and reads; a folder without ``format`` is read as this one.
FORMAT = "pad.demonstration/1"
META = "meta.json"
SKELETON_FILES = ("skeleton.npz", "skeleton.csv")
_FORMAT_RE = re.compile(r"^pad\.demonstration/([0-9]+)$")


def view_file(object_id: str, k: int) -> str:
    """Where view ``k`` of ``object_id`` goes, relative to the folder."""
    return f"turntable/{object_id}/view_{k:02d}.ply"


def state_file(step: int) -> str:
    """Where the model of the assembled part after action ``step`` (1-based) goes."""
    return f"states/step_{step}.ply"


@dataclass(frozen=True, eq=False)
class RigCamera:
    """``meta.json["camera"]``: the calibration (T_cam_turntable) and what else the rig knows.

    ``extra`` holds the keys this format does not define, kept as they were given (a rig file's
    own notes survive an import).
    """

    T_cam_turntable: FloatArray
    intrinsics: Intrinsics | None = None
    T_world_cam: FloatArray | None = None
    model: str | None = None
    elevation_deg: float | None = None
    distance_m: float | None = None
    tf_frames: tuple[str, str] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        put(out, "model", self.model)
        put(out, "intrinsics", None if self.intrinsics is None else self.intrinsics.to_dict())
        put(out, "T_world_cam", as_list(self.T_world_cam))
        out["T_cam_turntable"] = self.T_cam_turntable.tolist()
        put(out, "elevation_deg", self.elevation_deg)
        put(out, "distance_m", self.distance_m)
        put(out, "tf_frames", None if self.tf_frames is None else list(self.tf_frames))
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, data: Any, where: str) -> RigCamera:
        if not isinstance(data, dict) or "T_cam_turntable" not in data:
            raise DemoFolderError(f"{where}: needs camera.T_cam_turntable (4x4, the turntable frame in the camera frame)")
        d = data
        intr = None
        if d.get("intrinsics") is not None:
            from perception.clouds import Intrinsics

            try:
                intr = Intrinsics.from_dict(d["intrinsics"])
            except CloudError as err:
                raise DemoFolderError(f"{where}: camera.{err.message}") from None
        frames = d.get("tf_frames")
        if frames is not None and not (isinstance(frames, list) and len(frames) == 2 and all(isinstance(f, str) for f in frames)):
            raise DemoFolderError(f"{where}: camera.tf_frames must be [camera frame, turntable frame]")
        known = ("T_cam_turntable", "intrinsics", "T_world_cam", "model", "elevation_deg", "distance_m", "tf_frames")
        return cls(
            T_cam_turntable=matrix(d["T_cam_turntable"], where, "camera.T_cam_turntable"),
            intrinsics=intr,
            T_world_cam=opt_matrix(d.get("T_world_cam"), where, "camera.T_world_cam"),
            model=opt_str(d.get("model"), where, "camera.model"),
            elevation_deg=opt_number(d.get("elevation_deg"), where, "camera.elevation_deg"),
            distance_m=opt_number(d.get("distance_m"), where, "camera.distance_m"),
            tf_frames=None if frames is None else (frames[0], frames[1]),
            extra={k: v for k, v in d.items() if k not in known},
        )


@dataclass(frozen=True, eq=False)
class RigTurntable:
    """``meta.json["turntable"]``: the plate's radius and, from the simulated rig, its markers."""

    radius_m: float | None = None
    T_world_turntable: FloatArray | None = None
    marker_size_m: float | None = None
    markers: tuple[FloatArray, ...] | None = None
    rotation_axis: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        put(out, "T_world_turntable", as_list(self.T_world_turntable))
        put(out, "radius_m", self.radius_m)
        put(out, "marker_size_m", self.marker_size_m)
        put(out, "markers", None if self.markers is None else [T.tolist() for T in self.markers])
        put(out, "rotation_axis", self.rotation_axis)
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, data: Any, where: str) -> RigTurntable:
        d = json_object(data, where, "turntable")
        markers = d.get("markers")
        if markers is not None and not isinstance(markers, list):
            raise DemoFolderError(f"{where}: turntable.markers must list 4x4 marker poses")
        radius = opt_number(d.get("radius_m"), where, "turntable.radius_m")
        if radius is not None and radius <= 0:
            raise DemoFolderError(f"{where}: turntable.radius_m must be positive")
        known = ("radius_m", "T_world_turntable", "marker_size_m", "markers", "rotation_axis")
        return cls(
            radius_m=radius,
            T_world_turntable=opt_matrix(d.get("T_world_turntable"), where, "turntable.T_world_turntable"),
            marker_size_m=opt_number(d.get("marker_size_m"), where, "turntable.marker_size_m"),
            markers=None if markers is None else tuple(
                matrix(m, where, f"turntable.markers[{k}]") for k, m in enumerate(markers)),
            rotation_axis=opt_str(d.get("rotation_axis"), where, "turntable.rotation_axis"),
            extra={k: v for k, v in d.items() if k not in known},
        )


@dataclass(frozen=True)
class SkeletonInfo:
    """``meta.json["skeleton"]``: the stream's file, rate and channels, and where it came from."""

    file: str
    rate_hz: float | None = None
    channels: tuple[str, ...] = ()
    camera: str | None = None  # the simulated tracker's viewpoint
    topic: str | None = None  # the bag topic an import took it from

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.file}
        put(out, "rate_hz", self.rate_hz)
        out["channels"] = list(self.channels)
        put(out, "camera", self.camera)
        put(out, "topic", self.topic)
        return out

    @classmethod
    def from_json(cls, data: Any, where: str) -> SkeletonInfo:
        d = json_object(data, where, "skeleton")
        name = opt_str(d.get("file"), where, "skeleton.file") or SKELETON_FILES[0]
        if name not in SKELETON_FILES:
            raise DemoFolderError(f"{where}: skeleton.file must be {' or '.join(SKELETON_FILES)}; got '{name}'")
        channels = d.get("channels", [])
        if not isinstance(channels, list) or not all(isinstance(c, str) for c in channels):
            raise DemoFolderError(f"{where}: skeleton.channels must list channel names")
        return cls(name, opt_number(d.get("rate_hz"), where, "skeleton.rate_hz"), tuple(channels),
                   opt_str(d.get("camera"), where, "skeleton.camera"), opt_str(d.get("topic"), where, "skeleton.topic"))


@dataclass(frozen=True)
class View:
    """One turntable view: its file, the turntable angle it was taken at, and (imported) its scan."""

    file: str
    angle_rad: float
    frame: str = "camera"
    topic: str | None = None
    t_s: float | None = None  # seconds from the recording's first message

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.file}
        put(out, "topic", self.topic)
        put(out, "t_s", self.t_s)
        out["angle_rad"] = self.angle_rad
        out["frame"] = self.frame
        return out

    @classmethod
    def from_json(cls, data: Any, where: str, what: str) -> View:
        if not isinstance(data, dict) or "file" not in data or "angle_rad" not in data:
            raise DemoFolderError(f"{where}: {what} entries need file and angle_rad")
        frame = data.get("frame", "camera")
        if frame != "camera":
            raise DemoFolderError(f"{where}: {what} views are camera-frame scans (frame 'camera'); got '{frame}'")
        return cls(relative(data["file"], where, f"{what} file"), number(data["angle_rad"], where, f"{what} angle_rad"),
                   frame, opt_str(data.get("topic"), where, f"{what} topic"), opt_number(data.get("t_s"), where, f"{what} t_s"))


@dataclass(frozen=True)
class ScanRecord:
    """One scan a state model was made from (imported folders): topic, time, frame, angle."""

    topic: str
    t_s: float
    frame: str
    angle_rad: float | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"topic": self.topic, "t_s": self.t_s}
        put(out, "angle_rad", self.angle_rad)
        out["frame"] = self.frame
        return out


@dataclass(frozen=True)
class StateModel:
    """``meta.json["states"][i-1]``: how the model after action ``step`` was made."""

    step: int
    file: str
    frame: str = "turntable"
    views: int | None = None
    angles_rad: tuple[float, ...] | None = None
    scans: tuple[ScanRecord, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"step": self.step, "file": self.file, "frame": self.frame}
        put(out, "views", self.views)
        put(out, "angles_rad", None if self.angles_rad is None else list(self.angles_rad))
        put(out, "scans", None if self.scans is None else [s.to_json() for s in self.scans])
        return out

    @classmethod
    def from_json(cls, data: Any, where: str, k: int) -> StateModel:
        what = f"states[{k}]"
        if not isinstance(data, dict):
            raise DemoFolderError(f"{where}: {what} must be an object with step and file")
        step = data.get("step")
        if not isinstance(step, int) or isinstance(step, bool) or step != k + 1:
            raise DemoFolderError(f"{where}: {what}.step must be {k + 1} (states are listed in order from 1)")
        file = relative(data.get("file", state_file(step)), where, f"{what}.file")
        if file != state_file(step):
            raise DemoFolderError(f"{where}: {what}.file must be {state_file(step)}")
        if data.get("frame", "turntable") != "turntable":
            raise DemoFolderError(f"{where}: {what}.frame must be 'turntable' (state models are fused)")
        angles = data.get("angles_rad")
        if angles is not None and not isinstance(angles, list):
            raise DemoFolderError(f"{where}: {what}.angles_rad must list angles")
        scans = data.get("scans")
        if scans is not None and not isinstance(scans, list):
            raise DemoFolderError(f"{where}: {what}.scans must list scans")
        views = data.get("views")
        if views is not None and (not isinstance(views, int) or isinstance(views, bool) or views < 0):
            raise DemoFolderError(f"{where}: {what}.views must be a count")
        return cls(step, file, "turntable", views,
                   None if angles is None else tuple(number(a, where, f"{what}.angles_rad") for a in angles),
                   None if scans is None else tuple(_scan(s, where, f"{what}.scans") for s in scans))


@dataclass(frozen=True, eq=False)
class DemoMeta:
    """``meta.json``: the rig's calibration and what every file of the folder holds.

    views: object id -> its views, in the order written (an object whose every view was empty
    has none and no ``turntable/<id>/`` folder). placements: T_turntable_object per id where
    the rig knows how the object stood (the simulator does). imported: ``pad import-bag``'s
    account of the recording (``perception.bags``), kept as written.
    """

    camera: RigCamera
    views: Mapping[str, tuple[View, ...]]
    simulated: bool = False
    rate_hz: float | None = None
    turntable: RigTurntable | None = None
    skeleton: SkeletonInfo | None = None
    placements: Mapping[str, FloatArray] = field(default_factory=dict)
    states: tuple[StateModel, ...] = ()
    imported: Mapping[str, Any] | None = None
    format: str = FORMAT

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": self.format, "simulated": self.simulated}
        put(out, "rate_hz", self.rate_hz)
        out["camera"] = self.camera.to_json()
        put(out, "turntable", None if self.turntable is None else self.turntable.to_json())
        put(out, "skeleton", None if self.skeleton is None else self.skeleton.to_json())
        out["views"] = {oid: [v.to_json() for v in vs] for oid, vs in self.views.items()}
        if self.placements:
            out["placements"] = {oid: T.tolist() for oid, T in self.placements.items()}
        out["states"] = [s.to_json() for s in self.states]
        put(out, "imported", None if self.imported is None else dict(self.imported))
        return out

    @classmethod
    def from_json(cls, data: Any, where: str) -> DemoMeta:
        if not isinstance(data, dict):
            raise DemoFolderError(f"{where}: must hold a JSON object")
        fmt = check_format(data.get("format", FORMAT), where)
        views = data.get("views", {})
        if not isinstance(views, dict):
            raise DemoFolderError(f"{where}: views must map each object id to its list of views")
        parsed: dict[str, tuple[View, ...]] = {}
        for oid, entries in views.items():
            if not isinstance(entries, list):
                raise DemoFolderError(f"{where}: views.{oid} must list the scans with their angle_rad")
            parsed[oid] = tuple(View.from_json(e, where, f"views.{oid}") for e in entries)
        states = data.get("states", [])
        if not isinstance(states, list):
            raise DemoFolderError(f"{where}: states must list the state models")
        imported = data.get("imported")
        if imported is not None and not isinstance(imported, dict):
            raise DemoFolderError(f"{where}: imported must be an object")
        simulated = data.get("simulated", False)
        if not isinstance(simulated, bool):
            raise DemoFolderError(f"{where}: simulated must be true or false")
        return cls(
            camera=RigCamera.from_json(data.get("camera"), where),
            views=parsed,
            simulated=simulated,
            rate_hz=opt_number(data.get("rate_hz"), where, "rate_hz"),
            turntable=None if data.get("turntable") is None else RigTurntable.from_json(data["turntable"], where),
            skeleton=None if data.get("skeleton") is None else SkeletonInfo.from_json(data["skeleton"], where),
            placements=placements_from_json(data.get("placements"), where),
            states=tuple(StateModel.from_json(s, where, k) for k, s in enumerate(states)),
            imported=imported,
            format=fmt,
        )


def check_format(value: Any, where: str) -> str:
    """The folder's ``format`` if this module reads it; DemoVersionError or DemoFolderError otherwise."""
    m = _FORMAT_RE.match(value) if isinstance(value, str) else None
    if m is None:
        raise DemoFolderError(f"{where}: format {json.dumps(value)} is not a demonstration folder's ({FORMAT})")
    if value != FORMAT:
        raise DemoVersionError(f"{where}: format {value} is not read by this PAD, which reads {FORMAT}")
    return str(value)


def placements_from_json(data: Any, where: str) -> dict[str, FloatArray]:
    """``placements``: object id -> T_turntable_object (4x4); absent is none."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise DemoFolderError(f"{where}: placements must map object ids to 4x4 matrices")
    return {str(k): matrix(v, where, f"placements.{k}") for k, v in data.items()}




def _scan(data: Any, where: str, what: str) -> ScanRecord:
    if not isinstance(data, dict) or "topic" not in data or "t_s" not in data:
        raise DemoFolderError(f"{where}: {what} entries need topic and t_s")
    return ScanRecord(str(data["topic"]), number(data["t_s"], where, f"{what} t_s"), str(data.get("frame", "camera")),
                      opt_number(data.get("angle_rad"), where, f"{what} angle_rad"))
