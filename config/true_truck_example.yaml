# A "true" truck for the calibration study (README "Calibrating the model to your truck", issue 15).
# It is the reference truck (config/reference_truck.yaml) as a real one might differ from the guessed
# values: tyre damping 45 instead of 30 kN s/m per tyre, I_yy +20 % (2.1e6 / 6.0e6 kg m^2), rear tyres
# stiffer (4,200 instead of 3,500 kN/m). Everything else is the reference truck's.
#
# It is the truth the synthetic IMU is simulated from (hop-monitor synth long_haul --truck THIS); the
# monitor is then told the reference truck, and hop-monitor calibrate must find these values from the bag.
# Not a truck to run the monitor with: that is the file calibrate writes.
/**/hop_monitor:  # this node in any namespace (a bare "hop_monitor:" is /hop_monitor only)
  ros__parameters:
    truck:
      id: "true-truck-example"
      mass_empty_kg: 153000.0
      mass_full_kg: 380000.0
      iyy_empty_kg_m2: 2100000.0
      iyy_full_kg_m2: 6000000.0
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
      tyre_stiffness_rear_n_per_m: 4200000.0
      tyre_damping_front_n_s_per_m: 45000.0
      tyre_damping_rear_n_s_per_m: 45000.0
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
