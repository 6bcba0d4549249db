# state_publisher: robot_description (the hand's URDF, latched) and /tf for RViz: world -> palm
# and world -> object from sim_bridge's poses, the hand's links from joint_states.
state_publisher:
  ros__parameters:
    # world_frame and hand_frame (the URDF's root link): config/shared.yaml
    object_frame: object
    # The links from joint_states, as robot_state_publisher would; the launch file sets this
    # false where it starts robot_state_publisher (apt ROS 2).
    publish_link_transforms: true
