# sim_bridge (tmd_torque.ros.sim_bridge_node): the MuJoCo simulated hand. A plain node: every
# parameter is read_only (read when the node starts: the model, the scenario, the stepping) or
# dynamic (applied from the next tick). Format: tmd_torque/ros/parameters.py.
sim_bridge:
  object_spec:
    type: string
    default_value: ""
    description: "object spec (tmd_torque.objects); empty: the grasp's own object"
    read_only: true
  grasp_file:
    type: string
    default_value: ""
    description: >-
      grasp file (JSON); empty: the built-in example (tmd_torque.sim.examples.box_pinch_grasp,
      a 4 x 10 x 10 cm box of 0.2 kg)
    read_only: true
  grasp_index:
    type: int
    default_value: 0
    description: which grasp of the file (0-based)
    validation:
      bounds<>: GRASP_INDEX
    read_only: true
  object_mass_kg:
    type: double
    default_value: 0.0
    description: "> 0: override the object's mass (kg); 0: the object's own"
    validation:
      bounds<>: [0.0, 20.0]   # 0 or tmd_torque.bounds.OBJECT_MASS_KG (checked at load)
    read_only: true
  seed:
    type: int
    default_value: 0
    description: seed of the object pose noise
    validation:
      bounds<>: SEED
    read_only: true
  control_rate_hz:
    type: double
    default_value: 500.0
    description: control rate, set-points act per period (Hz; the real hand's controller runs 500)
    validation:
      bounds<>: CONTROL_RATE_HZ
    read_only: true
  k_p_nm_per_rad: {shared: true, read_only: true}   # the actuators are built with it
  k_d_nms_per_rad: {shared: true, read_only: true}
  joint_state_rate_hz:
    type: double
    default_value: 100.0
    description: joint_states and pose topics rate, sim time (Hz); the stepping follows it
    validation:
      bounds<>: RATE_HZ
    read_only: true
  point_cloud_rate_hz:
    type: double
    default_value: 1.0
    description: points topic rate, sim time (Hz); 0 switches it off
    validation:
      bounds<>: OPTIONAL_RATE_HZ
    dynamic: true
  markers_rate_hz:
    type: double
    default_value: 10.0
    description: contact_markers rate, sim time (Hz); 0 switches them off
    validation:
      bounds<>: OPTIONAL_RATE_HZ
    dynamic: true
  marker_scale_m_per_n:
    type: double
    default_value: 0.02
    description: arrow length per newton of contact force (m/N)
    validation:
      bounds<>: MARKER_SCALE_M_PER_N
    dynamic: true
  status_rate_hz:
    type: double
    default_value: 2.0
    description: /diagnostics rate, wall time (Hz)
    validation:
      bounds<>: RATE_HZ
    dynamic: true
  camera:
    position_m: {shared: true, read_only: true}
    look_at_m: {shared: true, read_only: true}
    width:
      type: int
      default_value: 160
      description: depth image width (pixels)
      validation:
        bounds<>: CAMERA_PIXELS
      read_only: true
    height:
      type: int
      default_value: 120
      description: depth image height (pixels)
      validation:
        bounds<>: CAMERA_PIXELS
      read_only: true
    fov_deg:
      type: double
      default_value: 45.0
      description: vertical field of view (deg)
      validation:
        bounds<>: CAMERA_FOV_DEG
      read_only: true
    max_range_m:
      type: double
      default_value: 3.0
      description: depth range (m)
      validation:
        bounds<>: CAMERA_RANGE_M
      read_only: true
    include_table:
      type: bool
      default_value: false
      description: >-
        points: also the table-top hits (free space and support plane for shape completion);
        else the object's only (the hand's never)
      read_only: true
  command_timeout_s:
    type: double
    default_value: 0.2
    description: hold the last valid set-point without a fresh one for this long (s)
    validation:
      bounds<>: TIMEOUT_S
    dynamic: true
  real_time_factor:
    type: double
    default_value: 1.0
    description: sim seconds per wall second; 0 as fast as possible
    validation:
      bounds<>: REAL_TIME_FACTOR
    read_only: true   # 0 and > 0 step on different timers
  tick_rate_hz:
    type: double
    default_value: 250.0
    description: rate of the stepping timer, wall time (Hz)
    validation:
      bounds<>: RATE_HZ
    read_only: true
  max_lag_s:
    type: double
    default_value: 0.1
    description: sim time backlog that is dropped instead of caught up (s)
    validation:
      bounds<>: TIMEOUT_S
    dynamic: true
  publish_clock:
    type: bool
    default_value: false
    description: publish /clock (sim time) and stamp with it
    read_only: true
  world_frame: {shared: true, read_only: true}
  object_frame: {shared: true, read_only: true}
  lift:
    speed_m_s:
      type: double
      default_value: 0.03
      description: arm lift speed while the lifting force exceeds the object's weight (m/s)
      validation:
        bounds<>: LIFT_SPEED_M_S
      read_only: true
    max_height_m:
      type: double
      default_value: 0.1
      description: the arm stops after this rise (m)
      validation:
        bounds<>: LIFT_HEIGHT_M
      read_only: true
  pin_publishers:
    type: bool
    default_value: true
    description: >-
      take set-points and gravity_ramp only from the one publisher pinned on each topic
      (tmd_torque.ros.pinning)
    read_only: true
