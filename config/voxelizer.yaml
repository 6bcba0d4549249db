# voxelizer: the object observation of paper Eq. (7) / Sec. IV-A, a 48^3 signed distance grid in
# the hand frame, from a depth point cloud (completed) or from a known object mesh. The
# parameters, their defaults, ranges and which may change at run time:
# tmd_torque/ros/params/voxelizer.yaml; the frames and camera pose: config/shared.yaml. This file
# only overrides (floats as 1.0, never 1).
/**/voxelizer:
  # nothing overridden: the schema's defaults are this deployment's values, e.g.
  # completion:
  #   method: visible_hull
  ros__parameters: {}
