# The SPEC of issue 10, as written: circulation at 1°/s, 3 latitudes × 2 speeds, 30 min.
compass: roitenberg1964          # preset or YAML file, as --compass
manoeuvre: circulation           # circulation | steady | speed-change | course-change
start: zero                      # zero | steady
duration_s: 1800
step_s: 1.0
axes:                            # the grid is the product of the axes; a scalar is a one-point axis
  latitude_deg: [60, 70, 80]
  speed_mps: [10, 15]
  turn_rate_rad_s: 0.01745
  initial_course_deg: 90
runs: 1                          # random-torque runs per point (seeds derived from the point)
torque_psd: 0.0                  # or an axis
metrics: [max_abs_x1, rms_x1, max_abs_alpha_star, final_var_x1]
