# Acceleration deviation: speed changes from 0 to 5..25 m/s on courses 0..315°, at 60° and 70°,
# with the design angle of each compass variant from (5.4) at 60°.
compass: roitenberg1964
compass_overrides:
  design_latitude_deg: 60
manoeuvre: speed-change
start: steady
duration_s: 2400
step_s: 1.0
axes:
  latitude_deg: [60, 70]
  speed_mps: 0
  final_speed_mps: {start: 5, stop: 25, step: 5}
  acceleration_mps2: 0.1
  initial_course_deg: {start: 0, stop: 315, step: 45}
  change_time_s: 60
  spring_constant: [0.0137293, 0.02]
metrics: [max_abs_x1, rms_x1, max_abs_alpha_star, time_above_threshold]
threshold_arcmin: 10
