# The plant's (simulator's or hardware driver's) report of its run: sent every 0.5 s while it
# runs, and once more with final = true when the run ends (duration reached, fault, or stop).
# Chamber arrays are ordered [chamber 1 of ankle, knee, hip, chamber 2 of ankle, knee, hip];
# chamber 1 is the piston side (area A1), chamber 2 the rod side (A2). Pressures are absolute.

std_msgs/Header header            # stamp = the newest sample's stamp
bool final                        # true on the last report of the run
string fault                      # why the run ended early (one line); empty if it did not
string mode                       # lockstep | realtime

# timing
float64 t_s                       # s, machine time reached (steps x control period)
uint64 steps                      # control periods stepped
uint64 samples_published
float64 wall_s                    # s, wall time since the first sample
float64 rate_hz                   # Hz, steps / wall_s
# realtime only (zero in lockstep; latencies NaN when there are none)
uint64 commands_received
uint64 commands_late              # answered later than one control period
uint64 commands_missing           # samples never answered
uint64 stale_ticks                # periods in which 0 V was applied because the command was stale
float64 latency_ms_p50            # ms, sense-to-actuate: while running over the last 1000 commands,
float64 latency_ms_p99            #   in the final report over the whole run
float64 latency_ms_max

# hydraulics since the start of the run (MODEL.md §4)
string flow_law                   # orifice | paper_eq1 (simulator); a driver says what it measures
float64[6] p_max_pa               # Pa, highest chamber pressure
float64[6] p_min_pa               # Pa, lowest chamber pressure
float64[6] time_above_supply_s    # s, time spent above the supply pressure
float64[6] relief_open_s          # s, time the chamber's relief valve was open
float64[6] relief_volume_m3       # m^3, oil passed by the relief valve (chamber -> tank)
uint32[6] relief_openings         # times the relief valve opened
float64[6] check_open_s           # s, time the anti-cavitation check valve was open
float64[6] check_volume_m3        # m^3, oil passed by the check valve (tank -> chamber)
uint32[6] check_openings          # times the check valve opened
bool[6] relief_open               # the relief valve is open now
