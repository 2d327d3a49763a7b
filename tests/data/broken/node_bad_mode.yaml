# an invalid common node parameter
# expect: mode :: must be one of
/**:
  ros__parameters:
    scenario: set3
    high_level: farc
    low_level: c2
    shank_load: true
    mode: fast
    duration_s: 0.0
    gains_file: ''
hydroexo_plant:
  ros__parameters:
    min_subscribers: 3
    settle_s: 0.5
    start_timeout_s: 30.0
    command_timeout_s: 10.0
    publish_truth: true
hydroexo_monitor:
  ros__parameters:
    record_dir: ''
    summary_path: ''
    status_period_s: 1.0
