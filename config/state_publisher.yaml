# state_publisher: robot_description (the hand's URDF, latched) and /tf for RViz. The
# parameters and their defaults: tmd_torque/ros/params/state_publisher.yaml; the frames:
# config/shared.yaml. This file only overrides: the launch file sets publish_robot_description
# and publish_link_transforms false where it starts robot_state_publisher (apt ROS 2).
/**/state_publisher:
  ros__parameters:
    publish_robot_description: true
    publish_link_transforms: true
