# gyrocompass_node: every parameter with its default (gyrocompass_node --help describes each).
# Use: gyrocompass_node --ros-args --params-file config/gyrocompass_node.yaml
# The compass itself is chosen by `compass` (a preset or a compass file, see the README).
gyrocompass_node:
  ros__parameters:
    use_sim_time: false
    compass: "roitenberg1964"
    design_latitude_deg: 60.0
    rate_hz: 10.0
    max_step_s: 3.5
    torque_psd: [0.0, 0.0, 0.0, 0.0]
    seed: 0
    start: "steady"
    start_heading_error_deg: 0.0
    damping: "oil"
    damping_k: 0.7
    damping_k_ew: -1.0
    damping_tau_s: 805.8779979652536
    damping_driver: "apparent"
    tilt_damping_ratio: 0.33
    valve: "auto"
    correction: "auto"
    manual_speed_mps: 0.0
    manual_latitude_deg: 60.0
    input_timeout_s: 2.0
    frame_id: "gyrocompass"
    nmea_udp: ""
    nmea_rate_hz: 10
    publish_true_heading: true
    velocity_source: "vel"
    odom_twist_frame: "body"
    heading_accuracy_deg: 0.25
    accel_window_s: 4.0
    input_latency_s: 0.5
    accel_fit_order: 2
    output_time: "present"
    max_speed_mps: 60.0
    max_acceleration_mps2: 5.0
    gap_restart_s: 60.0
    cog_min_speed_mps: 0.5
    bag_path: ""
