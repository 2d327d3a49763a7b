# Set3 (paper Fig. 5): FARC fixed; C1 vs C2 in the low level (Table 1 gains for each pairing).
name: set3
description: "cascade, FARC fixed: C1 vs C2 in the low level"
duration_s: 20.0
reference: intent
runs:
  - {label: "FARC+C1", high_level: farc, low_level: c1}
  - {label: "FARC+C2", high_level: farc, low_level: c2}
