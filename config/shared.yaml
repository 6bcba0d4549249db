# The values of the parameters several nodes share (declared once, with ranges and
# descriptions, in tmd_torque/ros/params/shared.yaml): this deployment's hand and camera, set here
# once for every node. bringup and the launch file pass this file to every node before the
# node's own config/<node>.yaml; `/**` matches every node, and a node that does not declare a
# name ignores it. Do not repeat these names in the nodes' own files
# (test/test_shared_parameters.py checks that, and that every node reads them).
/**:
  ros__parameters:
    # The hand's joint impedance tau = k_p (q_d - q) - k_d qdot: sim_bridge's actuators simulate
    # it, impedance_setpoint inverts it for the set-points of Eq. 8 (q_d = tau / k_p + q_m).
    # One value for every joint (impedance_setpoint alone also takes a per-joint list).
    k_p_nm_per_rad: 5.0
    k_d_nms_per_rad: 0.3
    # The fixed depth camera in the world frame: sim_bridge renders the point cloud from it, the
    # voxelizer completes shapes seen from it (0.54 m from the object).
    camera:
      position_m: [0.45, 0.0, 0.3]
      look_at_m: [0.0, 0.0, 0.05]
    # Frame ids: the fixed world frame (sim_bridge's poses and cloud, the voxelizer's input,
    # state_publisher's tf parent), the hand frame (the palm, the URDF's root link) and the
    # object frame (sim_bridge's hand_pose is the hand in it; state_publisher's tf child).
    world_frame: world
    hand_frame: palm
    object_frame: object
