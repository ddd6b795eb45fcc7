"""Shared test setup: DDS traffic stays on this machine (modules set their own ROS_DOMAIN_ID)."""

from local_dds import local_dds_env

local_dds_env()
