# a broken scenario file
# expect: runs :: labels must be unique
name: bad
duration_s: 5
reference: trajectory
runs: [{label: a, low_level: c1}, {label: a, low_level: c2}]
