"""`pad import-bag` (a recorded ROS 1/2 bag -> demonstration folder) and `pad export-bag` (back)."""

from __future__ import annotations

from pathlib import Path

import typer

from domains.errors import InputError
from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_input_file,
    check_output_dir,
    check_output_file,
    debug,
    emit_json,
    guard,
    info,
    stdout,
)


def _print_topics(bag: list[Path], json_out: bool) -> None:
    """`pad import-bag --list`: each topic's type, message count, first and last time."""
    from perception.bags import summarize

    s = summarize(bag)
    doc = {"bag": str(s.path), "ros": s.ros, "start_ns": s.start_ns, "duration_s": round(s.duration_s, 6),
           "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "start_s": round(t.start_s, 6),
                       "end_s": round(t.end_s, 6)} for t in s.topics]}
    if json_out:
        emit_json(doc)
        return
    stdout.print(f"{s.path}: ROS {s.ros}, {s.duration_s:.3f} s, {len(s.topics)} topics", markup=False)
    width = max([len(t.name) for t in s.topics] + [5])
    twidth = max([len(t.msgtype) for t in s.topics] + [4])
    stdout.print(f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'first s':>9}  {'last s':>9}", markup=False)
    for t in s.topics:
        stdout.print(f"{t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>7}  {t.start_s:>9.3f}  {t.end_s:>9.3f}",
                     markup=False)


def import_bag_cmd(
    bag: list[Path] = typer.Argument(..., metavar="BAG", help="A ROS 1 .bag file (or the files of a split recording) or a ROS 2 bag (folder, .db3 or .mcap)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Demonstration folder to write (absent, empty or a previous import)."),
    list_topics: bool = typer.Option(False, "--list", help="Only list the topics: type, messages, first/last time (s from the start)."),
    rig: Path | None = typer.Option(None, "--rig", help="Calibration JSON with camera.T_cam_turntable (a pad demonstrate meta.json is one)."),
    objects: list[str] = typer.Option([], "--object", help="ID=START:END (s from the bag start), ID=/topic or ID=/topic@START:END; repeat per object."),
    states: list[str] = typer.Option([], "--state", help="START:END or /topic of the scans after action i; repeat in order (1, 2, ...)."),
    labels: str | None = typer.Option(None, "--labels", help="std_msgs/String annotation topic ('object ID', 'state', 'none'); default: */label."),
    scans: str | None = typer.Option(None, "--scans", help="PointCloud2 or depth Image topic; default: the only PointCloud2 (else depth Image)."),
    color: str | None = typer.Option(None, "--color", help="Colour Image topic for depth images (rgb8/bgr8); default: the only non-depth Image."),
    camera_info: str | None = typer.Option(None, "--camera-info", help="CameraInfo of the depth images; default: beside the depth topic."),
    skeleton: str | None = typer.Option(None, "--skeleton", help="JointState (or Float64MultiArray) topic of the demonstrator's joint angles."),
    joints: str | None = typer.Option(None, "--joints", help="Comma-separated channels to keep; default: the paper's four arm angles if present, else all."),
    angle: str | None = typer.Option(None, "--angle", help="Turntable angle topic (Float64/Float32 rad, or JointState); default: */angle."),
    clock: str = typer.Option("header", "--clock", help="Message times: header (stamp, bag time if unset) or bag (receive time)."),
    no_extract: bool = typer.Option(False, "--no-extract", help="Scans already hold only the object (skip cropping to the turntable)."),
    max_views: int = typer.Option(12, "--max-views", min=0, help="Views kept per object or state, evenly spread in time (0: all)."),
    turntable_frame: str = typer.Option("turntable", "--turntable-frame", help="Clouds with this frame_id are fused models, not views."),
    radius: float | None = typer.Option(None, "--radius", min=0.01, help="Turntable radius (m); default: the rig file's, else 0.16."),
    tf: str | None = typer.Option(None, "--tf", help="CAMERA_FRAME:TURNTABLE_FRAME: take the calibration from the bag's /tf_static."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Convert a recorded demonstration (ROS 1/2 bag) into the folder `pad learn` reads."""
    from perception.bags import (
        ImportOptions,
        import_bag,
        parse_object,
        parse_selection,
        read_rig,
    )

    del seed  # nothing random here; the option is every command's
    if list_topics:
        _print_topics(bag, json_out)
        return
    if out is None:
        raise InputError("--out DIR is needed (or --list to show the topics)")
    check_output_dir("--out", out)
    check_input_file("--rig", rig)
    if rig is None and tf is None:
        raise InputError("--rig FILE.json (camera.T_cam_turntable) or --tf CAMERA:TURNTABLE (from /tf_static) is needed: "
                         "the camera-to-turntable calibration")
    frames = None
    if tf is not None:
        cam_frame, sep, tt_frame = tf.partition(":")
        if not sep or not cam_frame.strip() or not tt_frame.strip():
            raise InputError(f"--tf '{tf}': expected CAMERA_FRAME:TURNTABLE_FRAME (e.g. camera_rgb_optical_frame:turntable)")
        frames = (cam_frame.strip(), tt_frame.strip())
    names = tuple(n.strip() for n in joints.split(",") if n.strip()) if joints else None
    if joints is not None and not names:
        raise InputError("--joints needs at least one channel name")
    opts = ImportOptions(
        rig=read_rig(rig, need_transform=frames is None) if rig is not None else {}, tf_frames=frames, objects=tuple(parse_object(o) for o in objects), states=tuple(parse_selection(s) for s in states),
        label_topic=labels, scan_topic=scans, color_topic=color, info_topic=camera_info, skeleton_topic=skeleton,
        angle_topic=angle, joints=names, clock=clock, extract=not no_extract, max_views=max_views,
        turntable_frame=turntable_frame, radius_m=radius,
    )
    res = import_bag(bag, out, opts, progress=debug)
    doc2 = {"out": str(res.path), "bag": str(res.bag), "objects": dict(res.objects), "states": res.states,
            "skeleton_samples": res.samples, "channels": list(res.channels), "topics": dict(res.topics),
            "notes": list(res.notes)}
    if json_out:
        emit_json(doc2)
        return
    for note in res.notes:
        info(f"note: {note}")
    views = ", ".join(f"{k} {v}" for k, v in res.objects.items())
    info(f"wrote {res.path}: views {views}; {res.states} states; {res.samples} skeleton samples "
         f"({', '.join(res.channels)})")


def export_bag_cmd(
    demo: Path = typer.Argument(..., metavar="DEMO", help="A demonstration folder (pad demonstrate, pad import-bag)."),
    out: Path = typer.Option(..., "-o", "--out", help="Bag to write: NAME.bag (ROS 1) or a folder (ROS 2); never overwritten."),
    ros: int | None = typer.Option(None, "--ros", help="1 or 2; default from --out (.bag: 1, else 2)."),
    storage: str = typer.Option("sqlite3", "--storage", help="ROS 2 storage: sqlite3 or mcap."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Write a demonstration folder as a ROS 1/2 bag (scans, turntable angle, skeleton, annotations)."""
    from perception.bags import export_bag

    del seed
    if ros not in (None, 1, 2):
        raise InputError(f"--ros: unknown ROS version {ros}; known: 1, 2")
    if storage not in ("sqlite3", "mcap"):
        raise InputError(f"--storage: unknown storage '{storage}'; known: sqlite3, mcap")
    if out.suffix == ".bag" or ros == 1:
        check_output_file("--out", out)
    else:
        check_output_dir("--out", out)
    res = export_bag(demo, out, ros=ros, storage=storage)
    doc = {"out": str(res.path), "ros": res.ros, "topics": dict(res.topics)}
    if json_out:
        emit_json(doc)
    else:
        info(f"wrote {res.path} (ROS {res.ros}): " + ", ".join(f"{k} {v}" for k, v in res.topics.items()))


def register(app: typer.Typer) -> None:
    """Add `pad import-bag` and `pad export-bag`."""
    app.command("import-bag")(guard(import_bag_cmd))
    app.command("export-bag")(guard(export_bag_cmd))
