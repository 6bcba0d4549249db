"""The node suite: one list used by the bring-up command and by the launch file, and the topics
of a grasp episode (what the recorder writes and the replay reads)."""

#: A node's section in its configuration file: ``/**/<node>``, the node in any namespace (a plain
#: ``<node>`` key matches only ``/<node>``: a node started in a namespace, ``bringup
#: --namespace`` or the launch file's ``namespace``, would silently get none of its file).
def node_section(node: str) -> str:
    return f"/**/{node}"


#: The parameters several nodes share (``/**:``; k_p, k_d, the camera pose, frame ids), in
#: share/tmd_torque/config/: given to every node before its own configuration file.
SHARED_CONFIG = "shared.yaml"

#: (executable in lib/tmd_torque/, its configuration file in share/tmd_torque/config/).
SUITE: tuple[tuple[str, str], ...] = (
    ("sim_bridge", "sim_bridge.yaml"),
    ("impedance_setpoint", "impedance_setpoint.yaml"),
    ("torque_predictor", "torque_predictor.yaml"),
    ("voxelizer", "voxelizer.yaml"),
    ("state_publisher", "state_publisher.yaml"),
)

#: The frame-id parameters of config/shared.yaml that name the hand's own frames: with a frame
#: prefix (bringup --frame-prefix, the launch file's frame_prefix) each becomes
#: ``<prefix><value>``; ``world_frame`` is the fixed frame several hands share.
PREFIXED_FRAMES: tuple[str, ...] = ("hand_frame", "object_frame")

#: The managed (lifecycle) nodes of the suite (``tmd_torque.ros.lifecycle``), in activation
#: order: bringup starts them with ``autostart:=false``, configures all, then activates them in
#: this order (the set-point node last, once its torque source serves) and deactivates them in
#: the reverse order when it stops (the set-points first).
MANAGED_NODES: tuple[str, ...] = ("torque_predictor", "impedance_setpoint")

#: The plain (unmanaged) nodes' readiness: a node is in the graph as soon as its rclpy Node
#: exists, before the rest of its constructor ran (sim_bridge builds its scenario, the voxelizer
#: compiles its kernels: tens of seconds on a cold cache under load); the publisher named here
#: is made after that work, so its presence in the graph says the node serves. bringup waits for
#: them before it reports the suite up (and starts the demo).
READY_PUBLISHERS: dict[str, str] = {
    "sim_bridge": "hand_epoch",
    "voxelizer": "sdf_grid",
    "state_publisher": "/tf_static",
}

#: Topics of a grasp episode: name -> (message type ``pkg/msg/Type``, QoS role). Roles:
#: ``sensor`` (best effort), ``reliable`` (reliable, depth 100 for recording), ``latched``
#: (reliable + transient local).
EPISODE_TOPICS: dict[str, tuple[str, str]] = {
    "joint_states": ("sensor_msgs/msg/JointState", "sensor"),
    "torques": ("tmd_torque_msgs/msg/JointTorques", "reliable"),
    "hand_position_controller/commands": ("std_msgs/msg/Float64MultiArray", "reliable"),
    "gravity_ramp": ("tmd_torque_msgs/msg/GravityRamp", "reliable"),
    "object_pose": ("geometry_msgs/msg/PoseStamped", "sensor"),
    "hand_pose": ("geometry_msgs/msg/PoseStamped", "sensor"),
    "hand_pose_world": ("geometry_msgs/msg/PoseStamped", "sensor"),
    "lift_pose": ("geometry_msgs/msg/PoseStamped", "sensor"),
    "sdf_grid": ("tmd_torque_msgs/msg/SdfGrid", "latched"),
    "contact_markers": ("visualization_msgs/msg/MarkerArray", "sensor"),
    "sim_bridge/scenario": ("std_msgs/msg/String", "latched"),
    # every node's status (sim_bridge's mode, rejections, lift; tmd_torque.ros.diagnostics)
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", "reliable"),
    # what a viewer (Foxglove, RViz) needs to show the hand move in a bag: the links' and poses'
    # transforms (tf2_ros's dynamic broadcaster: reliable, volatile), the fixed ones and the
    # URDF (latched: reliable + transient local, as tf2_ros and robot_state_publisher offer them)
    "/tf": ("tf2_msgs/msg/TFMessage", "reliable"),
    "/tf_static": ("tf2_msgs/msg/TFMessage", "latched"),
    "robot_description": ("std_msgs/msg/String", "latched"),
}
