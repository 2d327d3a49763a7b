# Runs long enough to kill something while they go: 8 samples x 2 pairs of 3 s.
name: slow
scenario: set3
duration_s: 3.0
pairs:
  - {high_level: farc, low_level: c1}
  - {high_level: farc, low_level: c2}
sampling: {method: monte_carlo, samples: 8, seed: 3}
factors:
  - {name: valve_gain, paths: [plant.valves.flow_gain_1_m3_per_s_sqrtPa_V, plant.valves.flow_gain_2_m3_per_s_sqrtPa_V], relative: 0.1}
