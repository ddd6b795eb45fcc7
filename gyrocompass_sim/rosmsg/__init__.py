"""The message layer: the one message contract (:mod:`.contract`: topics, types, field meanings,
diagnostics keys, the flag rule, encode/decode pairs) and the sensor behind it (:mod:`.pipeline`).
Needs the ROS message packages, not rclpy spinning.
"""
