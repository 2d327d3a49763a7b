# Output of the high-level (human motion intention / admittance) layer: desired back-plate pose
# and the joint reference derived from it, with the adaptation state.

std_msgs/Header header   # stamp = stamp of the measurement this intent was computed from
float64[3] x_m           # m, m, rad: desired back-plate pose (x, y, orientation)
float64[3] q_m           # rad: desired joint angles (ankle, knee, hip)
float64[3] force_integral # N*s, N*s, N*m*s: x1, integral of the interaction wrench
float64[6] theta_f       # K_theta (3: m/N, m/N, rad/(N*m)) then Delta_1n (3: m, m, rad): adapted intent parameters
float64[3] z1            # N*s, N*s, N*m*s: z1 = x1 - x1d, error of the force integral (desired force is zero)
