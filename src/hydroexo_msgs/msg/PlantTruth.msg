# Ground truth of the simulated plant, for the monitor / evaluation only (never used by the controller).

std_msgs/Header header # stamp = simulation time of this sample
float64[3] x_h         # m, m, rad: human pose (x, y, orientation), ground truth
float64[3] x_e         # m, m, rad: exoskeleton contact (back-plate) pose
bool fault             # 1 (flag): true if the simulator injected / detected a fault
string fault_reason    # human-readable fault description, empty if none
bool finished          # 1 (flag): true on the last sample of the run (duration reached or fault)
