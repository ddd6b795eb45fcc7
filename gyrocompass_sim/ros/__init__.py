"""ROS 2 nodes of gyrocompass_sim: ``gyrocompass_node`` (the sensor) and ``ship_motion_node``.

Thin nodes: parameters, subscriptions, timers and publishing. The sensor logic is ROS-free
(:mod:`gyrocompass_sim.sensor`), the message contract is :mod:`gyrocompass_sim.rosmsg.contract`.
Importing this package does not import rclpy.
"""
