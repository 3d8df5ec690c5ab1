# HRP-4 on the LIP: the parameters of Sect. V-A of the paper.
# Read by `python -m ismpc_ros simulate --robot hrp4` and by every node (ROS 2 params format).
/**:
  ros__parameters:
    robot_name: hrp4
    mass_kg: 39.0
    com_height_m: 0.75
    gravity_mps2: 9.81
    footprint_x_m: 0.08           # d_z,x
    footprint_y_m: 0.08           # d_z,y
    admissible_x_m: 0.5           # d_a,x
    admissible_y_m: 0.16          # d_a,y
    foot_separation_m: 0.2        # ell
    sampling_time_s: 0.01         # delta
    horizon_steps: 100            # C, T_c = 1 s
    step_duration_s: 0.5          # candidate T_s
    double_support_duration_s: 0.2
    step_duration_min_s: 0.2
    step_duration_max_s: 0.65
    feasibility_margin_x_m: 0.005
    feasibility_margin_y_m: 0.005
    zmp_velocity_max_mps: 1.5
    swing_velocity_max_mps: 1.0
    footstep_weight: 10000.0      # mu (not given in the paper)
    swing_height_m: 0.05
    divergence_threshold_m: 0.5
    walk_velocity_mps: [0.1, 0.0]
    max_step_yaw_rad: 0.3        # per-step rotation limit, about 17 deg per step (not in the paper)
    tail_preview_s: 3.0
    sta_swing_time_bound: false  # LIP reproduction of Sect. V: see doc/reproduction.md, 'The swing-time bound'
    sta_first_interval_margin: false  # the paper's QP-STA (delta = 0.01 s: the first interval costs < 1.5 mm)
    sta_adapt_next_step: true    # Sect. V-C: re-time the next step when QP-STA is infeasible
    qp_backend: daqp
    swing_profile: speed_bound   # at v_sw_max, then wait above the footstep (the paper's bound)
