# a broken scenario file
# expect: disturbances.d2.frequency_hz :: must be >= 0
name: bad
duration_s: 5
reference: trajectory
disturbances: {d2: {amplitude: [1, 1, 1], frequency_hz: -1}}
runs: [{label: a, low_level: c1}]
