# The reference sensitivity study (docs/model.md §5), with the source's own conventions (preset
# `thesis`, the default of `hop-monitor sweep`): 17 x 5^9 = 33,203,125 cases per scenario. It
# reproduces the published feasibility rows exactly (docs/model.md §5, §7.13).
#
# Each parameter is either {min, max, count} (evenly spaced, ends included) or a fixed value.
# A scenario may override any parameter; everything else comes from the truck params file
# (mass = empty mass + payload; wheelbase, tyre size, radii, tyre counts), except what the
# `truck:` block below sets. The `model:` block wins over the params file's monitor.* switches.
# config/physical_grid.yaml is the same study with this project's physically-motivated choices.
zeta_sm: 0.05
model:
  speed_kind: wheel                  # the table speed is the wheel speed V0 = omega_r0 r_r; V = V0 (1 - s_r0) (§7.12)
  power_check_includes_slip: true    # P_r0 = F_r0 r_r omega_r0 = F_r0 V0 with a wheel speed (eq. 2.17, §7.2)
  full_pitch: true                   # eq. 3.8, the appendix's varying moment arms (§7.6)
truck:
  power_max_w: 1864250.0             # 2,500 hp at 745.7 W/hp (the source's rating; §5)
parameters:
  tyre_stiffness_front_n_per_m: {min: 1000000.0, max: 6000000.0, count: 5}
  tyre_stiffness_rear_n_per_m: {min: 1000000.0, max: 6000000.0, count: 5}
  tyre_damping_front_n_s_per_m: {min: 5000.0, max: 55000.0, count: 5}
  tyre_damping_rear_n_s_per_m: {min: 5000.0, max: 55000.0, count: 5}
  rolling_resistance: {min: 0.01, max: 0.05, count: 5}
  grade_deg: {min: -9.1, max: 9.1, count: 17}    # evenly spaced in angle; "16 % (9.1 deg)" is the end point (§7.1)
  h_m: {min: 2.531, max: 5.905, count: 5}
  speed_mph: {min: 5.0, max: 35.0, count: 5}     # 5 to 35 mph in 7.5 mph steps (8.05 to 56.33 km/h)
scenarios:
  empty:
    payload_t: 0.0
    iyy_kg_m2: {min: 500000.0, max: 3000000.0, count: 5}
    a_m: {min: 2.950, max: 3.186, count: 5}
  full:
    payload_t: 227.0
    iyy_kg_m2: {min: 2000000.0, max: 8000000.0, count: 5}
    a_m: {min: 3.540, max: 4.130, count: 5}
