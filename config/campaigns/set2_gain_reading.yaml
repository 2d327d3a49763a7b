# Set2 (FARC vs FDRC, C2 fixed) under other readings of Table 1 (MODEL.md §6 leaves the reading
# open; issue 16). Ours: K1 = k1·K_f,0 and Γ1(Δ1n) = γ·K_f,0. The literal reading drops K_f,0:
# k1 and γ x K (500 in x, y; 50 in θz). A full grid over both scalings and the interface
# stiffness K (which the design model knows: model.*), FARC+C2 against FDRC+C2.
name: set2_gain_reading
description: "Set2 FARC vs FDRC over readings of Table 1: gamma and k1 scaled, interface stiffness"
scenario: set2
pairs:
  - {high_level: fdrc, low_level: c2}
  - {high_level: farc, low_level: c2}
sampling: {method: grid}
factors:
  - name: gamma_scale                                   # x γ(Δ1n) = (2, 15, 2): 1 = ours, 500 = literal (x, y)
    path: gains.intent.with_c2.adaptation_delta_1n_per_s2
    scale: {values: [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 500.0]}
  - name: k1_scale                                      # x k1 = 8: 1 = ours; the literal reading (x 500:
    path: gains.intent.with_c2.k1_per_s                 # 4000 1/s) is beyond the validated 1000 1/s
    scale: {values: [0.25, 1.0, 4.0]}
  - name: stiffness_scale                               # x K = (500, 500, 50) of MODEL.md §3
    paths: [model.contact.stiffness_x_N_per_m, model.contact.stiffness_y_N_per_m, model.contact.stiffness_z_N_m_per_rad]
    scale: {values: [0.5, 1.0, 2.0]}
series: {fields: [x_h, theta_f], step_s: 0.02}
plots:
  - {x: gamma_scale, y: "force_rms[0]", log_x: true, log_y: true, title: "F_x RMS against the γ scale"}
  - {x: gamma_scale, y: "force_rms[1]", log_x: true, log_y: true, title: "F_y RMS against the γ scale"}
  - {x: k1_scale, y: "force_rms[1]", log_x: true, log_y: true, title: "F_y RMS against the k1 scale"}
