# A small campaign for the tests: 3 Latin-hypercube samples x 2 pairs of short runs.
name: small
scenario: set3
duration_s: 0.4
pairs:
  - {high_level: farc, low_level: c1}
  - {high_level: farc, low_level: c2}
sampling: {method: latin_hypercube, samples: 3, seed: 7}
fixed:
  scenario.noise.q_rad: 1.0e-4
factors:
  - {name: bulk_modulus, path: plant.hydraulics.bulk_modulus_Pa, scale: {log_uniform: [0.5, 2.0]}}
  - {name: shank_load_kg, path: scenario.shank_load.mass_kg, value: {uniform: [0.0, 5.0]}}
  - {name: noise_level, path: scenario.noise.q_rad, scale: {uniform: [0.0, 2.0]}}
