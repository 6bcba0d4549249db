# sim_bridge: the MuJoCo simulated hand standing in for the real one (tmd_torque.sim.bridge).
# The parameters, their defaults, ranges and which may change at run time:
# tmd_torque/ros/params/sim_bridge.yaml; k_p, k_d, the camera pose and frames:
# config/shared.yaml. This file only overrides (floats as 1.0, never 1).
/**/sim_bridge:
  ros__parameters:
    # the scenario (the launch file's `grasp_file` and `object` arguments read these): empty,
    # the built-in example grasp on its own object
    object_spec: ""
    grasp_file: ""
    # the depth camera also sees the table top (free space and support plane for the
    # voxelizer's shape completion)
    camera:
      include_table: true
