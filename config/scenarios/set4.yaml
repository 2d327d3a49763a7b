# Set4 (paper Figs. 6-8): a 2.72 kg point load on the shank at L_Gs, unknown to the controllers;
# FARC+C1 vs FARC+C3. Each pair runs with the load from t = 0, with the load attached at t = 10 s
# (a load change, MODEL.md §7: only β1, β5 of the plant change, q and q̇ are continuous), and
# without it, so that "consistent under load" is a measured difference.
name: set4
description: "2.72 kg shank load unknown to the controllers: FARC+C1 vs FARC+C3, with and without the load"
duration_s: 20.0
reference: intent
shank_load: {mass_kg: 2.72, at_m: 0.2828}
runs:
  - {label: "FARC+C1", high_level: farc, low_level: c1}
  - {label: "FARC+C3", high_level: farc, low_level: c3}
  - {label: "FARC+C1 no-load", high_level: farc, low_level: c1, shank_load: false}
  - {label: "FARC+C3 no-load", high_level: farc, low_level: c3, shank_load: false}
  - {label: "FARC+C1 load at 10 s", high_level: farc, low_level: c1, load_attach_at_s: 10.0}
  - {label: "FARC+C3 load at 10 s", high_level: farc, low_level: c3, load_attach_at_s: 10.0}
