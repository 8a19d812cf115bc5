# The reference sensitivity study (docs/model.md §5) with this project's physically-motivated
# choices (preset `physical`: `hop-monitor sweep --preset physical`): 17 x 5^9 = 33,203,125 cases
# per scenario. config/reference_grid.yaml (preset `thesis`, the default) is the same study with
# the source's own conventions; docs/model.md §5 and §7 compare the two.
#
# Each parameter is either {min, max, count} (evenly spaced, ends included) or a fixed value.
# A scenario may override any parameter; everything else comes from the truck params file
# (mass = empty mass + payload; P_max, wheelbase, tyre size, radii, tyre counts).
zeta_sm: 0.05
model:
  speed_kind: ground                 # the table speed is the ground speed V; omega_r0 = V / (r_r (1 - s_r0)) (§7.12)
  power_check_includes_slip: true    # P_r0 = F_r0 r_r omega_r0: the power lost to slip is charged (eq. 2.17, §7.2)
  full_pitch: false                  # eqs. 3.4-3.5 as the source's main text writes them (§7.6)
parameters:
  tyre_stiffness_front_n_per_m: {min: 1000000.0, max: 6000000.0, count: 5}
  tyre_stiffness_rear_n_per_m: {min: 1000000.0, max: 6000000.0, count: 5}
  tyre_damping_front_n_s_per_m: {min: 5000.0, max: 55000.0, count: 5}
  tyre_damping_rear_n_s_per_m: {min: 5000.0, max: 55000.0, count: 5}
  rolling_resistance: {min: 0.01, max: 0.05, count: 5}
  grade_percent: {min: -16.0, max: 16.0, count: 17}   # 2 % steps, beta = atan(G / 100) (eq. 2.1, §7.1)
  h_m: {min: 2.531, max: 5.905, count: 5}
  speed_kmh: {min: 8.0, max: 56.3, count: 5}
scenarios:
  empty:
    payload_t: 0.0
    iyy_kg_m2: {min: 500000.0, max: 3000000.0, count: 5}
    a_m: {min: 2.950, max: 3.186, count: 5}
  full:
    payload_t: 227.0
    iyy_kg_m2: {min: 2000000.0, max: 8000000.0, count: 5}
    a_m: {min: 3.540, max: 4.130, count: 5}
