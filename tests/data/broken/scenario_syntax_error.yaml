# a broken scenario file
# expect: <file> :: not valid YAML
name: bad
runs: [{label: a, low_level: c1}
