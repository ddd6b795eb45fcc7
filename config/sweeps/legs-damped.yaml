# A damped compass (DAMPING.md's oil vessel, valve closed while manoeuvring) on a sequence of legs:
# the ballistic deviation over latitude and the N-S oil coefficient, and the ISO settling time.
compass: roitenberg1964
manoeuvre: legs
legs:                            # from speed_mps on initial_course_deg (axes)
  - {course_deg: 90, speed_mps: 12, hold_s: 1800, turn_rate_rad_s: 0.01}
  - {course_deg: 200, speed_mps: 6, hold_s: 1800, acceleration_mps2: 0.05}
  - {course_deg: 0, speed_mps: 10}
damping: oil
valve: auto
start: zero
duration_s: 21600
step_s: 1.0
axes:
  latitude_deg: [50, 60, 70]
  speed_mps: 10
  initial_course_deg: 0
  damping_k_ns: [0.5, 0.7]
runs: 1
metrics: [max_abs_x1, rms_x1, max_abs_alpha_star, final_x1, settle_time]
