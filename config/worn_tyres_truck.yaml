# Worn-tyre variant of the reference truck, for the "unstable" scenario and bags/synth/unstable:
# tyre damping at the study's minimum (5 kN s/m per tyre), front tyres at the maximum stiffness
# (6,000 kN/m), rear at 4,750 kN/m, loaded I_yy 3.5e6 kg m^2 and loaded CG height 5.0615 m
# (all inside the docs/model.md §5 ranges). Loaded on a 16 % descent at 56 km/h it power-hops.
/**/hop_monitor:  # this node in any namespace (a bare "hop_monitor:" is /hop_monitor only)
  ros__parameters:
    truck:
      id: "worn-tyres-250t"
      mass_empty_kg: 153000.0
      mass_full_kg: 380000.0
      iyy_empty_kg_m2: 1750000.0
      iyy_full_kg_m2: 3500000.0
      a_empty_m: 3.068
      a_full_m: 3.835
      h_empty_m: 3.3745
      h_full_m: 5.0615
      wheelbase_m: 5.9
      rolling_radius_front_m: 1.687
      rolling_radius_rear_m: 1.687
      tyres_front: 2
      tyres_rear: 4
      tyre_stiffness_front_n_per_m: 6000000.0
      tyre_stiffness_rear_n_per_m: 4750000.0
      tyre_damping_front_n_s_per_m: 5000.0
      tyre_damping_rear_n_s_per_m: 5000.0
      tyre_width_m: 1.117
      tyre_diameter_m: 3.562
      rolling_resistance: 0.03
      power_max_w: 1864000.0
      retarding_power_max_w: 0.0
      efficiency: 1.0
      rubber_constant_n_per_m2: 400000.0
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
