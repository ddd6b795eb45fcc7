"""The ROS-free sensor: input samples and time base, acceleration estimator, the compass (integration,
re-integration on late inputs, prediction to the present), validity and status, the grid ticker, the
NMEA sentences, and the sensor's configuration. Plain samples and clock values in, plain outputs out;
nothing here imports rclpy or a message package.
"""
