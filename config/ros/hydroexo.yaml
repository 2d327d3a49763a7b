# hydroexo ROS 2 graph parameters (ros__parameters). The launcher (python -m hydroexo_control.bringup)
# applies its command-line options to a copy of this file and saves it with the results. Every node
# declares its parameters and refuses unknown or invalid ones at start.
/**:
  ros__parameters:
    scenario: set3            # config/scenarios/<name>.yaml or a path to a scenario file
    high_level: farc          # farc | fdrc | none (none: the scenario's trajectory drives the low level)
    low_level: c2             # c1 | c2 | c3
    shank_load: true          # apply the scenario's shank load (if any) to the simulated plant
    mode: lockstep            # lockstep (simulated time, deterministic) | realtime (1 kHz wall clock)
    duration_s: 0.0           # 0 = the scenario's duration
    gains_file: ""            # empty = config/controllers.yaml (+ the scenario's gain_overrides)

hydroexo_plant:
  ros__parameters:
    min_subscribers: 3        # joint_states subscribers to wait for: intent, motion, monitor
    wait_for_monitor: true    # and until the monitor hears commands, intents, controller state
    settle_s: 0.5             # then this long, for the rest of discovery
    start_timeout_s: 30.0
    command_timeout_s: 10.0   # lockstep: fault if the answer to a sample does not come
    publish_truth: true

hydroexo_monitor:
  ros__parameters:
    record_dir: ""            # the launcher sets OUT/bag
    summary_path: ""          # the launcher sets OUT/summary.json
    status_period_s: 1.0
    marker_rate_hz: 30.0      # the 3-D view (/hydroexo/markers, /robot_description, /tf in the bag); 0 = off
    foxglove_port: -1         # -1 = no live Foxglove server (bringup --foxglove [PORT] sets it)
