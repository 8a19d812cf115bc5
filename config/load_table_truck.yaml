# The reference 250-ton truck (config/reference_truck.yaml) with load-dependent tyre stiffness
# (docs/model.md §11, issue 15): each axle's 40.00R57-class tyre is described by its load-deflection
# table -- the load one tyre carries (N) at each radial deflection (m), one row per inflation pressure --
# and the stiffness at an operating point is the table's slope at the static load per tyre there
# (N_f0 / n_f, N_r0 / n_r, grade and acceleration included), scaled by tyre_table_scale_*.
#
# Where such data comes from: the tyre maker's load-deflection (static loaded radius) data for the size,
# ply/star rating and inflation pressure -- the curves in the maker's OTR engineering data book, or a
# measured plate test of the tyre on a press. The curves here are ILLUSTRATIVE, not a maker's: they are
# shaped to give 2.6-4.65 MN/m per tyre (stiffening with load and with pressure), i.e. about 3.0 MN/m at
# the empty truck's rear load (~195 kN per tyre), 3.9-4.3 MN/m at the loaded truck's ~610-650 kN per
# tyre, around the reference truck's constant 3.5 MN/m. Replace them with your tyres' data; a calibration
# (hop-monitor calibrate) fits tyre_table_scale_front/rear to the truck's observed modes.
#
# Everything else is the reference truck's.
/**/hop_monitor:  # this node in any namespace (a bare "hop_monitor:" is /hop_monitor only)
  ros__parameters:
    truck:
      id: "load-table-250t"
      mass_empty_kg: 153000.0
      mass_full_kg: 380000.0
      iyy_empty_kg_m2: 1750000.0
      iyy_full_kg_m2: 5000000.0
      a_empty_m: 3.068
      a_full_m: 3.835
      h_empty_m: 3.3745
      h_full_m: 4.218
      wheelbase_m: 5.9
      rolling_radius_front_m: 1.687
      rolling_radius_rear_m: 1.687
      tyres_front: 2
      tyres_rear: 4
      tyre_stiffness_front_n_per_m: 3500000.0
      tyre_stiffness_rear_n_per_m: 3500000.0
      tyre_damping_front_n_s_per_m: 30000.0
      tyre_damping_rear_n_s_per_m: 30000.0
      tyre_width_m: 1.117
      tyre_diameter_m: 3.562
      rolling_resistance: 0.03
      power_max_w: 1864000.0
      retarding_power_max_w: 0.0
      efficiency: 1.0
      rubber_constant_n_per_m2: 400000.0
      # Tyre stiffness from the load-deflection tables below (docs/model.md §11): each axle's k_t is the
      # slope dF/d(delta) at the operating point's static load per tyre. tyre_stiffness_*_n_per_m above
      # stay required (used when tyre_stiffness_model is "constant").
      tyre_stiffness_model: "load_table"
      tyre_table_front_deflection_m: [0.0, 0.04, 0.08, 0.12, 0.16, 0.20, 0.24]
      tyre_table_front_pressure_kpa: [600.0, 700.0]
      tyre_table_front_load_n: [0.0, 104000.0, 220000.0, 348000.0, 488000.0, 640000.0, 804000.0,   # 600 kPa
                                0.0, 116000.0, 246000.0, 390000.0, 548000.0, 720000.0, 906000.0]   # 700 kPa
      tyre_pressure_front_kpa: 650.0
      tyre_table_scale_front: 1.0
      tyre_table_rear_deflection_m: [0.0, 0.04, 0.08, 0.12, 0.16, 0.20, 0.24]
      tyre_table_rear_pressure_kpa: [600.0, 700.0]
      tyre_table_rear_load_n: [0.0, 104000.0, 220000.0, 348000.0, 488000.0, 640000.0, 804000.0,   # 600 kPa
                               0.0, 116000.0, 246000.0, 390000.0, 548000.0, 720000.0, 906000.0]   # 700 kPa
      tyre_pressure_rear_kpa: 700.0
      tyre_table_scale_rear: 1.0
    monitor:
      zeta_sm: 0.05
      full_pitch_equation: true
      power_check_includes_slip: true
      use_acceleration: true
      rate_hz: 20.0
      input_timeout_s: 1.0
      diagnostics_period_s: 1.0
      enter_cycles: 3
      exit_cycles: 10
      hysteresis: 0.01
      top_speed_mps: 15.64
      safe_speed_steps: 128
      uncertainty_fraction: 0.15
      uncertainty_levels: 3
    input:
      speed_type: "float64"
      grade_unit: "percent"
      payload_unit: "tonnes"
      speed_source: "topic"      # or "fixed" at speed_fixed_mps
      speed_fixed_mps: 0.0
      grade_source: "topic"      # or "fixed" at grade_fixed_percent, or "imu" (the IMU's f_x corrected for dV/dt)
      grade_fixed_percent: 0.0
      payload_source: "topic"    # or "fixed" at payload_fixed_t (a truck without a payload system)
      payload_fixed_t: 0.0
      speed_kind: "ground"
    estimator:
      backend: "filterpy"
    observe:                     # the IMU's observed modes (README "Watching the IMU")
      enabled: true
      window_s: 60.0
      update_period_s: 2.0
      hop_zeta_sigmas: 2.0
      hop_hold_s: 10.0
      calibration_sigmas: 3.0
      calibration_hold_s: 30.0
    imu:                         # the IMU's mount on base_link (REP 103; rpy as a URDF joint)
      x_m: 0.0
      y_m: 0.0
      z_m: 0.0
      roll_rad: 0.0
      pitch_rad: 0.0
      yaw_rad: 0.0
