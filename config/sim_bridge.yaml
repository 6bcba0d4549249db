# sim_bridge: the MuJoCo simulated hand standing in for the real one (tmd_torque.sim.bridge):
# protocol of paper Sec. V-A up to the closed grasp, then live joint impedance control (Eq. 8
# set-points from impedance_setpoint), the arm lifting with the gravity ramp's estimate (Sec.
# V-D) and a ray-cast depth camera. Floats are written as 1.0, never 1 (a double parameter).
/**/sim_bridge:
  ros__parameters:
    # Scenario. grasp_file empty: the built-in example (tmd_torque.sim.examples.box_pinch_grasp,
    # a 4 x 10 x 10 cm box of 0.2 kg); object_spec empty: the grasp's own object;
    # object_mass_kg 0.0: the object's own mass.
    object_spec: ""
    grasp_file: ""
    grasp_index: 0
    object_mass_kg: 0.0
    seed: 0
    # Joint impedance at 500 Hz as the real hand's controller; k_p, k_d: config/shared.yaml.
    control_rate_hz: 500.0
    # Output rates (sim time, Hz); 0.0 switches points / markers off.
    joint_state_rate_hz: 100.0
    point_cloud_rate_hz: 1.0
    markers_rate_hz: 10.0
    marker_scale_m_per_n: 0.02
    status_rate_hz: 2.0
    # Depth camera, 45 deg vertical field of view; its pose (world frame): config/shared.yaml.
    camera:
      width: 160
      height: 120
      fov_deg: 45.0
      max_range_m: 3.0
      # also the table-top hits (free space / support plane for shape completion)
      include_table: true
    # Watchdog: hold the last valid set-point without a fresh one for this long (s).
    command_timeout_s: 0.2
    # 1.0 = real time; 0.0 = as fast as possible. tick_rate_hz: the stepping timer (wall).
    real_time_factor: 1.0
    tick_rate_hz: 250.0
    max_lag_s: 0.1
    publish_clock: false
    # Arm model (Sec. V-D): rises at speed_m_s while the lifting force exceeds m g.
    lift:
      speed_m_s: 0.03
      max_height_m: 0.1
