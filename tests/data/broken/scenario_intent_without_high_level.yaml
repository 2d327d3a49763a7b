# a broken scenario file
# expect: runs[0].high_level :: needs farc or fdrc
name: bad
duration_s: 5
reference: intent
runs: [{label: a, low_level: c2}]
