# state_publisher (tmd_torque.ros.state_publisher_node): robot_description and /tf. A plain
# node: its parameters are read at start. Format: tmd_torque/ros/parameters.py.
state_publisher:
  world_frame: {shared: true, read_only: true}
  hand_frame: {shared: true, read_only: true}
  object_frame: {shared: true, read_only: true}
  frame_prefix:
    type: string
    default_value: ""
    description: >-
      put before every URDF link name (tf frames and robot_description), e.g. left/; hand_frame
      is then <frame_prefix>palm (bringup and the launch file set both from their frame_prefix)
    read_only: true
  publish_robot_description:
    type: bool
    default_value: true
    description: >-
      publish the URDF on robot_description (robot_state_publisher's job; the launch file
      sets it false where it starts robot_state_publisher)
    read_only: true
  publish_link_transforms:
    type: bool
    default_value: true
    description: >-
      publish the URDF's link transforms from joint_states (robot_state_publisher's job; false
      where it runs)
    read_only: true
