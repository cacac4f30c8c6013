"""The demonstration-folder format, ``pad.demonstration/1``: its one writer, reader and validator.

A demonstration folder is what the rig records while a person assembles parts: every part and
tool scanned on the turntable, the demonstrator's joint angles, and the assembled part scanned
after each action. The simulated rig (``pad demonstrate``) and the bag importer (``pad
import-bag``) write it; ``pad learn``, ``pad export-bag`` and part modelling read it. Layout
(``docs/demonstration-folder.md`` states every field)::

    meta.json                  what the rig knows: camera, turntable, skeleton, views, states
    turntable/<id>/*.ply       each object's views, extracted points in the camera frame
    skeleton.npz | .csv        joint angles over time (perception.skeleton)
    states/step_<i>.ply        the assembled part after action i = 1..n (turntable frame)
    truth.json                 simulated folders only: what really happened (never read by pad learn)

The dataclasses here are the folder's meta.json and truth.json; ``read_folder`` validates a
folder without loading a cloud (one ``DemoFolderError`` line naming the file and the fault),
``building`` writes one into a hidden sibling that is renamed into place when it is complete.
"""

from perception.demofolder.folder import (
    DemoFolder,
    building,
    peek_meta,
    read_folder,
    read_meta,
    write_meta,
    write_skeleton_stream,
    write_state,
    write_view,
)
from perception.demofolder.meta import (
    FORMAT,
    META,
    SKELETON_FILES,
    DemoMeta,
    RigCamera,
    RigTurntable,
    ScanRecord,
    SkeletonInfo,
    StateModel,
    View,
    check_format,
    placements_from_json,
    state_file,
    view_file,
)
from perception.demofolder.truth import (
    TRUTH,
    TRUTH_FORMAT,
    DemoTruth,
    TruthSegment,
    TruthStep,
    read_truth,
    write_truth,
)

__all__ = [
    "FORMAT", "META", "SKELETON_FILES", "TRUTH", "TRUTH_FORMAT",
    "DemoFolder", "DemoMeta", "DemoTruth", "RigCamera", "RigTurntable", "ScanRecord", "SkeletonInfo",
    "StateModel", "TruthSegment", "TruthStep", "View",
    "building", "check_format", "peek_meta", "placements_from_json", "read_folder", "read_meta", "read_truth",
    "state_file", "view_file", "write_meta", "write_skeleton_stream", "write_state", "write_truth", "write_view",
]
