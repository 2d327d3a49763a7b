# Set4's squat with a second sinusoid per joint (3.1 rad/s, 0.05 rad): a richer motion for the
# adaptation study (config/campaigns/set4_adaptation.yaml scales its amplitude, 0 = Set4 itself).
name: set4_two_sines
description: "Set4 with a second sinusoid per joint"
duration_s: 20.0
reference: intent
shank_load: {mass_kg: 2.72, at_m: 0.2828}
trajectory:
  components:
    - {amplitude_rad: [0.05, 0.05, 0.05], angular_frequency_rad_per_s: 3.1}
runs:
  - {label: "FARC+C3", high_level: farc, low_level: c3}
