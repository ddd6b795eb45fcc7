"""ROS 2 front of gyrocompass_sim: the gyrocompass node, the ship-motion node and NMEA output.

:class:`~gyrocompass_sim.ros.pipeline.CompassPipeline` holds all the node's logic without rclpy
spinning (messages and clock values in, messages out) for the node and for offline replay.
Importing this package does not import rclpy.
"""
