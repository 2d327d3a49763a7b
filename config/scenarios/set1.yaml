# Set1 (paper IV-B, Fig. 3): the low level alone. x_2d(t) is fed to the differentiator (13) in place
# of q_m; tracking error is reported as q − x_2d (MODEL.md §7). Adaptation off: C1 vs C2.
name: set1
description: "low level alone tracking x_2d: C1 (PID + VF) vs C2 (ARC, adaptation off)"
duration_s: 20.0
reference: trajectory
trajectory:                 # x_2d(t) = [-2 + s, 0.5 + s, s], s = 0.2 sin(pi/2 t - pi/2)
  center_rad: [-2.0, 0.5, 0.0]
  amplitude_rad: [0.2, 0.2, 0.2]
  angular_frequency_rad_per_s: 1.5707963267948966
  phase_rad: -1.5707963267948966
runs:
  - {label: "C1", low_level: c1}
  - {label: "C2", low_level: c2}
