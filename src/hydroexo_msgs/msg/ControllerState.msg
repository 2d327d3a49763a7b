# Diagnostics of the low-level joint controller (3 joints: ankle, knee, hip).

std_msgs/Header header              # stamp = stamp of the measurement this state belongs to
string low_level                    # active low-level law: c1 | c2 | c3
float64[3] q_m_hat                  # rad: filtered / estimated joint reference
float64[3] qd_m_hat                 # rad/s: its time derivative
float64[3] tracking_error           # rad: q - q_m_hat
float64[3] observer_velocity        # rad/s: ydot_r, velocity estimate of the observer
float64[3] z3                       # rad/s: third error variable (velocity error of the backstepping design)
float64[3] z4                       # N: fourth error variable (load force error P_L - P_Ld)
float64[3] load_force_desired       # N: P_Ld, desired load force of each cylinder
float64[17] theta_q                 # SI, per element: beta (7: kg*m^2 x3, kg*m x4), B_theta (3: N*m*s/rad), Delta_3n (3: N*m), beta_e (1: Pa), Delta_4n (3: N/s); see shared MODEL.md sec. 5
float64[17] theta_q_observer        # SI, same layout and units as theta_q: the observer's parameter estimates
uint32 saturation_count             # 1 (count): commands saturated at +-10 V since activation
bool fault                          # 1 (flag): true once a fault was detected
string fault_reason                 # human-readable fault description, empty if none
