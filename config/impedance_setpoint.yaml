# impedance_setpoint: torques -> position set-points q_d = tau / k_p + q_m (paper Eq. 8) and the
# gravity-estimate ramp (Sec. V-D). Floats are written as 1.0, never 1 (a double parameter).
/**/impedance_setpoint:
  ros__parameters:
    # A managed (lifecycle) node. true: it configures and activates itself at start, so that
    # anything starting it with this file and no lifecycle manager (ros2 launch with the
    # package's launch file, `ros2 run ... --params-file`, the fault tests) gets a serving node
    # as before; bringup, the suite's lifecycle manager, starts it with autostart:=false and
    # drives configure/activate over /impedance_setpoint/change_state itself.
    autostart: true
    joint_names: [f1_j0, f1_j1, f1_j2, f2_j0, f2_j1, f2_j2, f3_j0, f3_j1, f3_j2, f4_j0, f4_j1, f4_j2]
    # Joint stiffness k_p: config/shared.yaml (the authors' simulation of this hand used 3.69-5
    # N m/rad).
    # Torque limits (N m): abduction 1.0, proximal flexion 2.0, coupled middle 1.2. These can only
    # tighten the hand description's limits, never widen them.
    tau_min_nm: [-1.0, -2.0, -1.2, -1.0, -2.0, -1.2, -1.0, -2.0, -1.2, -1.0, -2.0, -1.2]
    tau_max_nm: [1.0, 2.0, 1.2, 1.0, 2.0, 1.2, 1.0, 2.0, 1.2, 1.0, 2.0, 1.2]
    # q_m of Eq. (8): latched (at the first torques after start / ramp start / ~/latch, as the
    # paper sets q_d from the closed grasp) or latest (pure torque control, for comparison).
    q_m_mode: latched
    max_torque_age_s: 0.25
    max_joint_state_age_s: 0.1
    ramp:
      f_g_start_n: 0.5
      f_g_max_n: 20.0
      rate_n_per_s: 2.0
      lift_height_threshold_m: 0.005
      publish_rate_hz: 50.0
      auto_start: false
