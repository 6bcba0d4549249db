# state_publisher: robot_description (the hand's URDF, latched) and /tf for RViz: world -> palm
# and world -> object from sim_bridge's poses, the hand's links from joint_states.
/**/state_publisher:
  ros__parameters:
    # world_frame, hand_frame (the URDF's root link) and object_frame: config/shared.yaml
    # robot_state_publisher's two jobs, done here where it is not installed (the PyPI-wheel
    # path): the URDF on robot_description and the links' transforms from joint_states. The
    # launch file sets both false where it starts robot_state_publisher (apt ROS 2).
    publish_robot_description: true
    publish_link_transforms: true
