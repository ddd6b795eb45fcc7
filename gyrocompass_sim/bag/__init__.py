"""Bag I/O: rosbag2 bags with MCAP storage (write, read, recover), live recording and playback.

The reading/writing API lives in :mod:`gyrocompass_sim.bag.bagio` (no ROS graph needed);
:mod:`.recorder` and :mod:`.player` need rclpy and are imported on demand.
"""

from .bagio import (
    BagCorruptError,
    BagError,
    BagExistsError,
    BagInfo,
    BagMessage,
    BagReader,
    BagWriter,
    TopicInfo,
    bag_info,
    deserialize,
    message_class,
    read_bag,
)

__all__ = [
    "BagCorruptError",
    "BagError",
    "BagExistsError",
    "BagInfo",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "TopicInfo",
    "bag_info",
    "deserialize",
    "message_class",
    "read_bag",
]
