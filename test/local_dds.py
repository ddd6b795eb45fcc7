"""DDS stays on this machine: the environment every ROS test sets before ``rclpy.init()``."""

import os

LOCAL_DDS = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def local_dds_env(domain_id: int | None = None) -> dict[str, str]:
    """Set in ``os.environ`` (inherited by child processes) and return the localhost-only DDS
    variables, with the test's ``ROS_DOMAIN_ID`` if given."""
    env = dict(LOCAL_DDS)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ.update(env)
    return env
