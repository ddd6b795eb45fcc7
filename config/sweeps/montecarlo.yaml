# Random torque about z at rest (§8.5): the variance growth of x1..x4 against (6.9), three latitudes,
# 500 runs per point. results.parquet has final_var_*; variance.parquet the growth over time.
compass: roitenberg1964
manoeuvre: steady
duration_s: 3600
step_s: 1.0
axes:
  latitude_deg: [50, 60, 75]
  speed_mps: 0
  torque_psd: [1.0e-6, 4.0e-6]
runs: 500
seed: 1
metrics: [final_var_x1, final_var_x2, final_var_x3, final_var_x4, max_abs_x1]
