# a broken scenario file
# expect: duration_s :: must be > 0
name: bad
duration_s: -5
reference: trajectory
runs: [{label: C1, low_level: c1}]
