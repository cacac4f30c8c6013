"""Recorded ROS 1 / ROS 2 bags <-> demonstration folders (``perception.demofolder``), with ``rosbags``.

``import_bag`` turns a recording of the PAD rig (Kinect point clouds or depth images on a
turntable, a joint-angle stream of the demonstrator) into the folder ``pad learn`` reads;
``export_bag`` writes a folder back as a bag (to replay it, or to try the importer).

Which scans show which object, and which are the models after each action, the user says:
by an annotation topic (``std_msgs/String`` "object bolt", "state", "none", published while
recording), by time windows (seconds from the bag's start, as ``summarize`` lists them) or by
a topic of its own. Choices and their reasons: ``docs/bags.md``.

One module per job: ``reader`` (the open bag, topics, /tf_static), ``decoders`` (message ->
arrays), ``selections`` (windows, topics, annotations), ``streams`` (skeleton and turntable
angle), ``scans`` (decode, crop, write views and states), ``importer`` and ``exporter``.
"""

from perception.bags.decoders import (
    camera_info_intrinsics,
    color_image_to_rgb,
    depth_image_to_metres,
    pointcloud2_to_array,
)
from perception.bags.exporter import (
    EXPORT_CAMERA_FRAME,
    EXPORT_TOPICS,
    ExportResult,
    export_bag,
    make_pointcloud2,
)
from perception.bags.importer import (
    DEFAULT_RADIUS_M,
    IMPORT_FORMAT,
    ImportOptions,
    ImportResult,
    import_bag,
    read_rig,
)
from perception.bags.reader import BagPath, BagSummary, TopicSummary, static_transform, summarize
from perception.bags.selections import Selection, parse_object, parse_selection

__all__ = [
    "DEFAULT_RADIUS_M", "EXPORT_CAMERA_FRAME", "EXPORT_TOPICS", "IMPORT_FORMAT",
    "BagPath", "BagSummary", "ExportResult", "ImportOptions", "ImportResult", "Selection", "TopicSummary",
    "camera_info_intrinsics", "color_image_to_rgb", "depth_image_to_metres", "export_bag", "import_bag",
    "make_pointcloud2", "parse_object", "parse_selection", "pointcloud2_to_array", "read_rig",
    "static_transform", "summarize",
]
