# The space gyrocompass (Roitenberg 1964, (3.1)): epsilon = 90 deg, kappa = 4B^2/(lmR) = (2B)^2/(lmR).
# A compass file (one top-level `compass:` mapping; NOT a ROS node parameter file: give it to the node as
# `-p compass:=config/space.yaml`). kappa is derived from 2B, lP, g and R when omitted; SI units.
compass:
  preset: space
  angular_momentum: 21.47656350      # 2B [N*m*s]
  pendulous_moment: 0.66292954       # lP [N*m]
  earth_radius: 6371000.0
  earth_rotation_rate: 7.2921e-5
  gravity: 9.81
  latitude_limit_deg: 85.0
  damping: none                      # none | oil | tilt (README "Damping")
