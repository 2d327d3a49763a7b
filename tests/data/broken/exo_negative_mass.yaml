# non-physical: negative mass
# expect: links.upper_body.mass_kg :: must be > 0
gravity_m_per_s2: 9.81
links:
  shank:
    mass_kg: 3.25
    length_m: 0.4987
    com_along_m: 0.2828
    com_normal_m: 0.0
    inertia_kg_m2: 0.0738
  thigh:
    mass_kg: 7.0
    length_m: 0.4287
    com_along_m: 0.2431
    com_normal_m: 0.0
    inertia_kg_m2: 0.1342
  upper_body:
    mass_kg: -47.5
    com_along_m: 0.1885
    com_normal_m: -0.05
    inertia_kg_m2: 2.9676
joint_damping_N_m_s_per_rad:
- 5.0
- 5.0
- 5.0
contact:
  distance_from_hip_m: 0.3
  stiffness_x_N_per_m: 500.0
  stiffness_y_N_per_m: 500.0
  stiffness_z_N_m_per_rad: 50.0
cylinders:
  piston_area_m2:
  - 0.00031416
  - 0.00031416
  - 0.00061575
  annulus_area_m2:
  - 0.0001131
  - 0.0001131
  - 0.00046181
  chamber1_volume_at_zero_m3:
  - 9.896e-05
  - 9.896e-05
  - 0.00019396
  chamber2_volume_at_zero_m3:
  - 2.0595e-05
  - 2.0595e-05
  - 8.4096e-05
  mount_a_m:
  - 0.06
  - 0.06
  - 0.06
  mount_b_m:
  - 0.3
  - 0.3
  - 0.3
  mount_square_angle_rad:
  - -2.0
  - 0.5
  - 0.0
valves:
  flow_gain_1_m3_per_s_sqrtPa_V:
  - 1.0e-08
  - 1.0e-08
  - 1.0e-08
  flow_gain_2_m3_per_s_sqrtPa_V:
  - 1.0e-08
  - 1.0e-08
  - 1.0e-08
  input_limit_V: 10.0
  flow_law: orifice
hydraulics:
  supply_pressure_Pa: 50000000.0
  tank_pressure_Pa: 100000.0
  bulk_modulus_Pa: 87000000.0
  pressure_sensor_max_Pa: 6.0e+7
  relief_valve: {crack_pressure_Pa: 5.25e+7, flow_coefficient_m3_per_s_Pa: 1.0e-10}
  check_valve: {flow_coefficient_m3_per_s_Pa: 1.0e-10}
shank_load:
  mass_kg: 0.0
  at_m: 0.2828
