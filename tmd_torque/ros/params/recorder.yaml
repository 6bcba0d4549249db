# recorder (tmd_torque.ros.recorder_node): a grasp episode to a rosbag2 bag (MCAP). A plain
# node: its parameters are read at start. Format: tmd_torque/ros/parameters.py.
recorder:
  output:
    type: string
    default_value: ""
    description: the rosbag2 bag directory to write (required; must not exist, its parent must)
    read_only: true
  topics:
    type: string_array
    default_from: true
    default_value: "tmd_torque.ros.suite:EPISODE_TOPICS"   # the names of that table
    description: topics to record (tmd_torque.ros.suite.EPISODE_TOPICS)
    validation:
      one_of<>: "tmd_torque.ros.suite:EPISODE_TOPICS"
    read_only: true
  flush_period_s:
    type: double
    default_value: 1.0
    description: "write and fsync the recording this often (s): what a crash can lose"
    validation:
      bounds<>: FLUSH_PERIOD_S
    read_only: true
  scenario:
    object_spec:
      type: string
      default_value: ""
      description: "scenario metadata stored in the bag: object_spec"
      read_only: true
    grasp_file:
      type: string
      default_value: ""
      description: "scenario metadata stored in the bag: grasp_file"
      read_only: true
    grasp_index:
      type: string
      default_value: ""
      description: "scenario metadata stored in the bag: grasp_index"
      read_only: true
    seed:
      type: string
      default_value: ""
      description: "scenario metadata stored in the bag: seed"
      read_only: true
    note:
      type: string
      default_value: ""
      description: "scenario metadata stored in the bag: note"
      read_only: true
