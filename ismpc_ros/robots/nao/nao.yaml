# NAO H25 V5: the parameters of Sect. VII of the paper (others as in Sect. V-A).
# Read by `python -m ismpc_ros simulate --robot nao` and by every node (ROS 2 params format).
/**:
  ros__parameters:
    robot_name: nao
    mass_kg: 5.3
    com_height_m: 0.245
    gravity_mps2: 9.81
    footprint_x_m: 0.05           # d_z,x
    footprint_y_m: 0.05           # d_z,y
    admissible_x_m: 0.16          # d_a,x
    admissible_y_m: 0.05          # d_a,y
    foot_separation_m: 0.1        # ell
    sampling_time_s: 0.05         # delta
    horizon_steps: 20             # C, T_c = 1 s
    step_duration_s: 0.5
    double_support_duration_s: 0.2
    step_duration_min_s: 0.3
    step_duration_max_s: 0.65
    feasibility_margin_x_m: 0.005
    feasibility_margin_y_m: 0.005
    zmp_velocity_max_mps: 1.5
    swing_velocity_max_mps: 1.0
    footstep_weight: 10000.0
    swing_height_m: 0.02
    divergence_threshold_m: 0.2
    walk_velocity_mps: [0.1, 0.0]
    max_step_yaw_rad: 0.35        # per-step rotation limit, about 20 deg per step (not in the paper)
    tail_preview_s: 1.5
    sta_swing_time_bound: true  # the robot's swing foot is bounded by v_sw_max
    sta_first_interval_margin: true  # QP-STA minds QP-MPC's first interval (delta = 0.05 s): doc/feasibility.md
    sta_adapt_next_step: true    # Sect. V-C: re-time the next step when QP-STA is infeasible
    qp_backend: daqp
    swing_profile: cubic         # lands on time at zero speed: joint speeds NAO can follow
