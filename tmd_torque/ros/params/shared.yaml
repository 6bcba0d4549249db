# Parameters several nodes read: defined here once; config/shared.yaml (a `/**` section) sets
# them for every node. A node's schema lists the ones it reads as `name: {shared: true}` with
# its own mutability. Format: tmd_torque/ros/parameters.py.
shared:
  k_p_nm_per_rad:
    type: double
    default_value: 5.0
    description: >-
      joint stiffness k_p of the hand's impedance controller, one value for every joint
      (N m/rad): sim_bridge's actuators simulate it, impedance_setpoint inverts it (Eq. 8,
      q_d = tau / k_p + q_m); the authors' simulation of this hand used 3.69-5
    validation:
      bounds<>: K_P_NM_PER_RAD
  k_d_nms_per_rad:
    type: double
    default_value: 0.3
    description: joint damping k_d of the hand's impedance controller (N m s/rad)
    validation:
      bounds<>: K_D_NMS_PER_RAD
  camera:
    position_m:
      type: double_array
      default_value: [0.45, 0.0, 0.3]
      description: >-
        the fixed depth camera's centre in the world frame (m): sim_bridge renders from it,
        the voxelizer completes shapes seen from it
      validation:
        fixed_size<>: 3
        bounds<>: POSITION_M
    look_at_m:
      type: double_array
      default_value: [0.0, 0.0, 0.05]
      description: the point the depth camera looks at, world frame (m)
      validation:
        fixed_size<>: 3
        bounds<>: POSITION_M
  world_frame:
    type: string
    default_value: world
    description: >-
      the fixed world frame id (sim_bridge's poses and cloud, the voxelizer's input,
      state_publisher's tf parent)
    validation:
      not_empty<>: true
  hand_frame:
    type: string
    default_value: palm
    description: the hand frame id (the palm, the URDF's root link; the SDF grid's frame)
    validation:
      not_empty<>: true
  object_frame:
    type: string
    default_value: object
    description: the object frame id (hand_pose is the hand in it; state_publisher's tf child)
    validation:
      not_empty<>: true
