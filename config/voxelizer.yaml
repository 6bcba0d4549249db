# voxelizer: the object observation of paper Eq. (7) / Sec. IV-A, a 48^3 signed distance grid in
# the hand frame, from a depth point cloud (completed) or from a known object mesh.
# Floats are written as 1.0, never 1 (a double parameter).
/**/voxelizer:
  ros__parameters:
    # world_frame (W: points, grasp_state.hand_pose, object_pose), hand_frame (the grid's frame)
    # and the camera pose: config/shared.yaml.
    grid:
      size: [48, 48, 48]        # paper Sec. IV-A
      resolution_m: 0.005       # 0.24 m cube
      # Centre of the cube in the hand frame: x -0.11..0.13, y -0.12..0.12, z 0.143..0.383 m,
      # from 10 mm below the palm's inner face (z = 0.153 m) over the whole fingertip workspace
      # (fingertips above the palm reach z <= 0.294 m); see tmd_torque/perception/sdf_grid.py.
      centre_hand_m: [0.01, 0.0, 0.263]
      truncation_m: 0.03        # 6 voxels
    # Mesh mode (the object is known): set one of these and publish object_pose.
    object_spec: ""             # e.g. ycb:006_mustard_bottle
    object_mesh: ""             # or a mesh file (m, its own frame = the object frame)
    object_id: ""
    # Point-cloud mode: the fixed camera (camera.position_m, shared), table plane z = table_z_m
    # as the support constraint.
    table_z_m: 0.0
    table_tol_m: 0.003
    crop_margin_m: 0.05
    min_object_points: 30
    drop_invalid_points: false  # true for organised clouds that mark missing returns with NaN
    completion:
      method: mirror_hull       # or visible_hull (no completion)
    # Rebuild rule: grid corners moved > rebuild_displacement_m relative to the object (half a
    # voxel), or a new cloud whose object points differ by > cloud_change_m (Chamfer).
    rebuild_displacement_m: 0.0025
    cloud_change_m: 0.003
    max_cloud_age_s: 1.0
    max_pose_age_s: 0.5
