"""Shared test setup: DDS traffic stays on this machine (modules set their own ROS_DOMAIN_ID)."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_LOCALHOST_ONLY"] = "1"
