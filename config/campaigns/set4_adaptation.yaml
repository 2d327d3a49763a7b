# Set4's claim that C3 learns the unknown 2.72 kg shank load (β1, β5): how far the estimates move
# toward the truth against the adaptation rates (Γ2 of the controller, Γo of the observer), on the
# paper's squat and on a richer one (a second sinusoid per joint; persistent excitation).
name: set4_adaptation
description: "Set4 FARC+C3: β progress against the controller and observer adaptation rates, two motions"
scenario: scenarios/set4_two_sines.yaml
pairs:
  - {high_level: farc, low_level: c3}
sampling: {method: grid}
factors:
  - {name: controller_rate_scale, path: gains.arc.adaptation.controller_rates, scale: {logspace: [0.1, 100.0, 4]}}
  - {name: observer_rate_scale, path: gains.arc.adaptation.observer_rates, scale: {logspace: [0.1, 100.0, 4]}}
  - name: second_sinusoid_scale                         # x 0.05 rad at 3.1 rad/s per joint; 0 = Set4's squat
    path: scenario.trajectory.components[0].amplitude_rad
    scale: {values: [0.0, 1.0]}
plots:
  - {x: controller_rate_scale, y: "beta_progress[0]", log_x: true, title: "β1 progress against the Γ2 scale"}
  - {x: observer_rate_scale, y: "beta_progress_observer[0]", log_x: true, title: "observer β1 progress against the Γo scale"}
