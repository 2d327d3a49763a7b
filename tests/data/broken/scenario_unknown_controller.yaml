# a broken scenario file
# expect: runs[0].low_level :: must be one of
name: bad
duration_s: 5
reference: intent
runs: [{label: x, high_level: farc, low_level: c4}]
