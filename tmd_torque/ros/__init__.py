"""ROS 2 glue: message <-> numpy conversion (``conversions``) and the nodes. Only this package
imports rclpy; the core of tmd_torque is ROS-free."""
