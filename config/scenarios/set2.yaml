# Set2 (paper Fig. 4): the cascade with C2 fixed; FDRC vs FARC. Human motion x_h = x_e(x_2d(t)).
name: set2
description: "cascade, low level C2 fixed: FDRC vs FARC"
duration_s: 20.0
reference: intent
runs:
  - {label: "FDRC+C2", high_level: fdrc, low_level: c2}
  - {label: "FARC+C2", high_level: farc, low_level: c2}
