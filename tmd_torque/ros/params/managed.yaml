# Parameters of every managed (lifecycle) node (tmd_torque.ros.lifecycle); the format:
# tmd_torque/ros/parameters.py.
managed:
  autostart:
    type: bool
    default_value: true
    description: >-
      configure and activate at start (no lifecycle manager: ros2 run, the launch file);
      bringup sets it false and drives the transitions over ~/change_state
    read_only: true   # decides what the constructor does
