# a broken scenario file
# expect: trajectory.amplitude_rad :: expected 3 elements
name: bad
duration_s: 5
reference: trajectory
trajectory: {amplitude_rad: [0.2]}
runs: [{label: a, low_level: c1}]
