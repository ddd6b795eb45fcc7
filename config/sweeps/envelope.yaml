# Operating envelope of the paper's compass in a circulation: worst ballistic deviation over
# latitude × speed × turn rate (7 × 6 × 3 × 2 = 252 points), 1 h at a 1 s step.
compass: roitenberg1964
manoeuvre: circulation
start: zero
duration_s: 3600
step_s: 1.0
axes:
  latitude_deg: {start: 50, stop: 80, step: 5}   # (5.4) has no design angle below ~46°
  speed_mps: {start: 5, stop: 30, step: 5}
  turn_rate_rad_s: [0.00873, 0.01745, 0.0349]
  initial_course_deg: [0, 90]
runs: 1
torque_psd: 0.0
threshold_arcmin: 30
metrics: [max_abs_x1, rms_x1, max_abs_alpha_star, time_above_threshold, final_x1]
