# The paper's compass (Roitenberg 1964, §9): a compass file (one top-level `compass:` mapping; NOT a ROS node
# parameter file: give it to the node as `-p compass:=config/roitenberg1964.yaml`). SI units, angles in *_deg.
# 2B = 219 000 gf*cm*s, kappa = 140 gf*cm, lP = 6760 gf*cm (1 gf*cm = 9.80665e-5 N*m).
# epsilon_deg omitted (null): computed from the design condition (5.4) at design_latitude_deg.
# Damping (README "Damping"): none here, as in the paper; add e.g. `damping: oil`, `damping_k: 0.70`,
# `damping_k_ew`, `damping_tau_s`, `damping_driver: apparent`, or `damping: tilt` with `tilt_damping_ratio`.
compass:
  preset: roitenberg1964
  angular_momentum: 21.47656350      # 2B [N*m*s]
  spring_constant: 0.013729310       # kappa [N*m]
  pendulous_moment: 0.66292954       # lP [N*m]
  epsilon_deg: null
  design_latitude_deg: 60.0
  earth_radius: 6371000.0            # R [m]
  earth_rotation_rate: 7.2921e-5     # U [rad/s]
  gravity: 9.81                      # g [m/s^2]
  latitude_limit_deg: 85.0
  damping: none                      # none | oil | tilt
