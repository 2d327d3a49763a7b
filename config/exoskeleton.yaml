# hydroexo — the exoskeleton model (paper Section IV-A and ../shared/MODEL.md §1–§5).
# SI units; the unit of every value is in its key name. Loaded and validated by
# hydroexo_control.model.ExoParams.from_yaml: a missing, unknown, mistyped or non-physical value is
# an error naming this file, the key and the rule.
gravity_m_per_s2: 9.81

links:
  shank:                      # link 1, ankle -> knee (paper values)
    mass_kg: 3.25
    length_m: 0.4987
    com_along_m: 0.2828       # COM along the link from the ankle
    com_normal_m: 0.0         # COM offset along n_1
    inertia_kg_m2: 0.0738     # about the COM
  thigh:                      # link 2, knee -> hip (paper values)
    mass_kg: 7.0
    length_m: 0.4287
    com_along_m: 0.2431
    com_normal_m: 0.0
    inertia_kg_m2: 0.1342
  upper_body:                 # link 3, hip -> shoulders (paper values)
    mass_kg: 47.5
    com_along_m: 0.1885
    com_normal_m: -0.05       # h_Gub
    inertia_kg_m2: 2.9676

joint_damping_N_m_s_per_rad: [5.0, 5.0, 5.0]   # B (ours)

contact:                      # back plate with the six-axis F/T sensor (ours)
  distance_from_hip_m: 0.30   # L_c, on the trunk axis
  stiffness_x_N_per_m: 500.0
  stiffness_y_N_per_m: 500.0
  stiffness_z_N_m_per_rad: 50.0

cylinders:                    # ankle, knee, hip
  piston_area_m2: [3.1416e-4, 3.1416e-4, 6.1575e-4]          # A1
  annulus_area_m2: [1.1310e-4, 1.1310e-4, 4.6181e-4]         # A2
  chamber1_volume_at_zero_m3: [9.8960e-5, 9.8960e-5, 1.9396e-4]  # V_h1 (at q_i = 0)
  chamber2_volume_at_zero_m3: [2.0595e-5, 2.0595e-5, 8.4096e-5]  # V_h2
  mount_a_m: [0.06, 0.06, 0.06]          # mount point on one link, from the joint (ours)
  mount_b_m: [0.30, 0.30, 0.30]          # mount point on the other link (ours)
  mount_square_angle_rad: [-2.0, 0.5, 0.0]   # q*: the mount is square here (ours)

valves:
  flow_gain_1_m3_per_s_sqrtPa_V: [1.0e-8, 1.0e-8, 1.0e-8]   # k_q1
  flow_gain_2_m3_per_s_sqrtPa_V: [1.0e-8, 1.0e-8, 1.0e-8]   # k_q2
  input_limit_V: 10.0
  # The plant's valve law (MODEL.md §4). orifice: each metering edge passes k·u·sgn(ΔP)·sqrt|ΔP|,
  # so the flow follows the pressure drop and reverses past P_s or P_r, as a real valve's does;
  # identical to eq. (1) while P_r <= P <= P_s. paper_eq1: eq. (1) as written (sqrt|ΔP| with the
  # sign of u, which keeps pumping a chamber past supply), without relief or check valves; for
  # comparison. The controllers' design model is (1) and (6) either way.
  flow_law: orifice

hydraulics:
  supply_pressure_Pa: 5.0e+7
  tank_pressure_Pa: 1.0e+5    # ours
  bulk_modulus_Pa: 8.7e+7
  pressure_sensor_max_Pa: 6.0e+7   # full scale of the chamber pressure sensors (ours): above = sensor fault
  relief_valve:               # one per chamber, to tank (ours, MODEL.md §4; flow_law orifice only)
    crack_pressure_Pa: 5.25e+7          # P_crack = 1.05 P_s
    flow_coefficient_m3_per_s_Pa: 1.0e-10   # Q = k_rv·max(0, P − P_crack)
  check_valve:                # anti-cavitation, one per chamber, from tank (ours; flow_law orifice only)
    flow_coefficient_m3_per_s_Pa: 1.0e-10   # Q = k_cv·max(0, P_r − P)

shank_load:                   # a point load carried on the shank (Set4: 2.72 kg at L_Gs)
  mass_kg: 0.0
  at_m: 0.2828
