# A signed distance field of the grasped object on a regular voxel grid in the hand (palm) frame
# (paper Sec. IV-A: 48^3 voxels, object transformed into the hand frame).
#
# Memory order: C order (row-major) over (x, y, z) -- z fastest:
#   data[(ix * size_y + iy) * size_z + iz] is the signed distance at the voxel centre
#   origin_m + resolution_m * (ix, iy, iz), expressed in header.frame_id (the hand frame).
# Values are positive outside the object, negative inside, clipped to [-truncation_m, truncation_m].

std_msgs/Header header           # frame_id: the hand frame; stamp: time of the observation
uint32 size_x                    # voxels along x (1)
uint32 size_y                    # voxels along y (1)
uint32 size_z                    # voxels along z (1)
float32 resolution_m             # edge length of one voxel (m)
geometry_msgs/Point origin_m     # centre of voxel (0, 0, 0) in the hand frame (m)
float32 truncation_m             # distances are clipped to +-truncation_m (m)
string object_id                 # the object the grid was built for (free text, may be empty)
string source                    # "mesh", "point_cloud_completed", ... how the grid was made
float32[] data                   # signed distances (m), size_x*size_y*size_z values, order above
