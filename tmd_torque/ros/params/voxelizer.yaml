# voxelizer (tmd_torque.ros.voxelizer_node): the object observation of Eq. (7) / Sec. IV-A, a
# 48^3 signed distance grid in the hand frame. A plain node: every parameter is read_only
# (read at start: the grid, the mode, the object) or dynamic (used from the next message).
# Format: tmd_torque/ros/parameters.py.
voxelizer:
  world_frame: {shared: true, read_only: true}
  hand_frame: {shared: true, read_only: true}
  grid:
    size:
      type: int_array
      default_value: [48, 48, 48]
      description: "voxels along x, y, z (paper Sec. IV-A: 48^3)"
      validation:
        fixed_size<>: 3
        bounds<>: [1, 128]   # tmd_torque.bounds.GRID_SIZE_MAX
      read_only: true
    resolution_m:
      type: double
      default_value: 0.005
      description: voxel edge (m; 0.24 m cube)
      validation:
        bounds<>: GRID_RESOLUTION_M
      read_only: true
    centre_hand_m:
      type: double_array
      default_value: [0.01, 0.0, 0.263]
      description: >-
        centre of the grid cube in the hand frame (m): x -0.11..0.13, y -0.12..0.12,
        z 0.143..0.383 m, from 10 mm below the palm's inner face over the whole fingertip
        workspace (tmd_torque/perception/sdf_grid.py)
      validation:
        fixed_size<>: 3
        bounds<>: POSITION_M
      read_only: true
    truncation_m:
      type: double
      default_value: 0.03
      description: distances clipped to +- this (m; 6 voxels)
      validation:
        bounds<>: GRID_TRUNCATION_M
      read_only: true
  object_spec:
    type: string
    default_value: ""
    description: "mesh mode: a tmd_torque.objects spec, e.g. ycb:006_mustard_bottle"
    read_only: true
  object_mesh:
    type: string
    default_value: ""
    description: "mesh mode: a mesh file (.stl/.obj/.ply, m, its own frame = the object frame)"
    read_only: true
  object_id:
    type: string
    default_value: ""
    description: "object_id of the published grid (empty: the spec or the file's stem)"
    read_only: true
  camera:
    position_m: {shared: true, read_only: true}
  table_z_m:
    type: double
    default_value: 0.0
    description: "point-cloud mode: height of the table plane, world frame (m)"
    validation:
      bounds<>: POSITION_M
    read_only: true
  table_tol_m:
    type: double
    default_value: 0.003
    description: points within this of the table plane are table (m)
    validation:
      bounds<>: THRESHOLD_M
    read_only: true   # the completion is configured with it
  crop_margin_m:
    type: double
    default_value: 0.05
    description: points farther than this outside the grid cube are ignored (m)
    validation:
      bounds<>: CROP_MARGIN_M
    dynamic: true
  min_object_points:
    type: int
    default_value: 30
    description: fewer object points than this near the hand and the cloud is rejected
    validation:
      bounds<>: OBJECT_POINTS
    dynamic: true
  drop_invalid_points:
    type: bool
    default_value: false
    description: drop NaN/inf points (organised clouds, is_dense false) instead of rejecting
    dynamic: true
  completion:
    method:
      type: string
      default_value: mirror_hull
      description: shape completion (tmd_torque.perception.completion.METHODS)
      validation:
        one_of<>: [mirror_hull, visible_hull]
      read_only: true
  rebuild_displacement_m:
    type: double
    default_value: 0.0025
    description: rebuild when the grid corners moved more than this relative to the object (m)
    validation:
      bounds<>: THRESHOLD_M
    dynamic: true
  cloud_change_m:
    type: double
    default_value: 0.003
    description: re-complete when a new cloud's object points differ by more than this (m)
    validation:
      bounds<>: THRESHOLD_M
    dynamic: true
  max_cloud_age_s:
    type: double
    default_value: 1.0
    description: older clouds are rejected (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  max_pose_age_s:
    type: double
    default_value: 0.5
    description: older grasp states and object poses are rejected (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  pin_publishers:
    type: bool
    default_value: true
    description: >-
      take grasp_state, hand_pose_world, object_pose and points only from the publisher pinned
      on each topic (tmd_torque.ros.pinning)
    read_only: true
