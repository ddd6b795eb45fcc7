"""Builders of the node's *input* messages (NavSatFix, TwistStamped, Odometry) from SI values.

Used by ``ship_motion_node``, by the tests and by offline tools that feed
:class:`~gyrocompass_sim.ros.pipeline.CompassPipeline`. No rclpy needed (message packages only).
"""

from __future__ import annotations

import math

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import NavSatFix, NavSatStatus

from .pipeline import ns_to_stamp


def fix_message(
    stamp_ns: int,
    latitude: float,
    longitude: float = 0.0,
    status: int = NavSatStatus.STATUS_FIX,
    frame_id: str = "gps",
) -> NavSatFix:
    """NavSatFix at latitude/longitude [rad] (written in degrees, as the message defines)."""
    msg = NavSatFix()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.status.status = int(status)
    msg.status.service = NavSatStatus.SERVICE_GPS
    msg.latitude = math.degrees(latitude)
    msg.longitude = math.degrees(longitude)
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    return msg


def vel_message(stamp_ns: int, v_east: float, v_north: float, frame_id: str = "gps") -> TwistStamped:
    """TwistStamped in ENU world axes (linear.x = east, linear.y = north) [m/s], as nmea_navsat_driver."""
    msg = TwistStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(v_east)
    msg.twist.linear.y = float(v_north)
    return msg


def odom_message(
    stamp_ns: int,
    heading: float,
    v_east: float,
    v_north: float,
    heading_rate: float = 0.0,
    east: float = 0.0,
    north: float = 0.0,
    frame_id: str = "odom",
    child_frame_id: str = "base_link",
) -> Odometry:
    """Odometry: ENU pose with yaw = π/2 − heading [rad], twist in the body frame (forward, left, up)
    from the ENU velocity [m/s], yaw rate = −heading_rate [rad/s]."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(east), float(north)
    yaw = math.pi / 2 - heading
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    s, c = math.sin(heading), math.cos(heading)
    msg.twist.twist.linear.x = v_east * s + v_north * c  # forward
    msg.twist.twist.linear.y = -v_east * c + v_north * s  # left
    msg.twist.twist.angular.z = -float(heading_rate)
    return msg
