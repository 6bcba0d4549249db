# What a torque prediction needs about the current grasp (paper Eq. 7: h, q, F_g; the observation o
# travels separately as an SdfGrid).

std_msgs/Header header           # stamp: time of the joint measurement; frame_id: the object/world frame of hand_pose
geometry_msgs/Pose hand_pose     # pose of the hand (palm) frame in header.frame_id: position (m), unit quaternion
string[] joint_names             # actuated joint names, same order as position_rad
float64[] position_rad           # measured joint angles (rad)
float64 f_g_n                    # magnitude of the gravitational force on the object (N), >= 0
