# Measured state of the hydraulic actuators (one entry per joint, same order as `name`).
# Published by the plant (simulator or hardware driver) to the controller.

std_msgs/Header header          # stamp = measurement time (sim or wall clock), frame_id unused
string[] name                   # joint names: ankle, knee, hip
float64[] p1                    # Pa, absolute pressure of the rod-less chamber (area A1)
float64[] p2                    # Pa, absolute pressure of the rod chamber (area A2)
float64[] load_force            # N, load force P_L = A1*p1 - A2*p2
float64[] cylinder_displacement # m, piston displacement of each cylinder
