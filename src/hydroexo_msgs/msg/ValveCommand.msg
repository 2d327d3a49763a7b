# Servo-valve command of the low-level controller (one entry per joint, same order as `name`).

std_msgs/Header header # stamp = stamp of the measurement (ActuatorState/JointState) this command answers
string[] name          # joint names: ankle, knee, hip
float64[] u            # V, servo-valve input voltage, saturated to [-10, +10]
bool[] saturated       # 1 (dimensionless): true where the unsaturated u exceeded +-10 V
uint32 sequence        # 1 (count): command number, +1 per command, wraps at 2^32
bool safe_state        # 1 (flag): true = zero-flow safe command (u = 0 V) issued because of a fault
