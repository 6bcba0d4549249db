#!/usr/bin/env bash
# SROS2 for the tmd_torque suite on an apt ROS 2 Jazzy install (ros-jazzy-sros2, Fast DDS with
# its security plugins). NOT for the PyPI-wheel install: its Fast DDS has no security plugins
# (docs/SECURITY.md). Untested on this project's machines (no apt ROS there): read it first.
#
#   scripts/sros2_setup.sh [KEYSTORE]        # default: ./sros2_keystore
#
# Makes a keystore, one enclave per node (/tmd_torque/<node>) and its permissions from a policy
# that allows each node exactly the topics and services it uses (below), then prints how to run
# the suite with security enforced.
set -euo pipefail
KEYSTORE=${1:-./sros2_keystore}
command -v ros2 >/dev/null || { echo "sros2_setup: no ros2 CLI (source /opt/ros/jazzy/setup.bash)" >&2; exit 1; }
ros2 security --help >/dev/null 2>&1 || { echo "sros2_setup: ros2 security missing (apt install ros-jazzy-sros2)" >&2; exit 1; }

POLICY=$(mktemp --suffix=.policy.xml)
trap 'rm -f "$POLICY"' EXIT

# common to every node: rosout, parameter events, the parameter services
common() {
  cat <<X
          <topics publish="ALLOW"><topic>rosout</topic><topic>parameter_events</topic><topic>/diagnostics</topic></topics>
          <services reply="ALLOW"><service>~/describe_parameters</service><service>~/get_parameters</service><service>~/get_parameter_types</service><service>~/list_parameters</service><service>~/set_parameters</service><service>~/set_parameters_atomically</service></services>
X
}
# a managed node's lifecycle interface
lifecycle() {
  cat <<X
          <topics publish="ALLOW"><topic>~/transition_event</topic></topics>
          <services reply="ALLOW"><service>~/change_state</service><service>~/get_state</service><service>~/get_available_states</service><service>~/get_available_transitions</service><service>~/get_transition_graph</service></services>
X
}
# profile NODE "pub topics" "sub topics" "services it serves" "services it calls" [managed]
profile() {
  local node=$1 pubs=$2 subs=$3 srvs=$4 calls=$5 managed=${6:-}
  echo "    <enclave path=\"/tmd_torque/$node\"><profiles><profile ns=\"/\" node=\"$node\">"
  common
  [ -n "$managed" ] && lifecycle
  [ -n "$pubs" ] && echo "          <topics publish=\"ALLOW\">$(for t in $pubs; do printf '<topic>%s</topic>' "$t"; done)</topics>"
  [ -n "$subs" ] && echo "          <topics subscribe=\"ALLOW\">$(for t in $subs; do printf '<topic>%s</topic>' "$t"; done)</topics>"
  [ -n "$srvs" ] && echo "          <services reply=\"ALLOW\">$(for s in $srvs; do printf '<service>%s</service>' "$s"; done)</services>"
  [ -n "$calls" ] && echo "          <services request=\"ALLOW\">$(for s in $calls; do printf '<service>%s</service>' "$s"; done)</services>"
  echo "    </profile></profiles></enclave>"
}
EPISODE="joint_states torques hand_position_controller/commands gravity_ramp hand_pose hand_pose_world object_pose lift_pose sdf_grid points sim_bridge/scenario hand_epoch contact_markers /diagnostics"
{
  echo '<?xml version="1.0" encoding="UTF-8"?>'
  echo '<policy version="0.2.0"><enclaves>'
  profile sim_bridge \
    "joint_states object_pose lift_pose hand_pose hand_pose_world points contact_markers ~/scenario hand_epoch /clock" \
    "hand_position_controller/commands gravity_ramp" \
    "~/load_scenario ~/reset ~/remove_table" ""
  profile impedance_setpoint "hand_position_controller/commands gravity_ramp" \
    "torques joint_states hand_epoch object_lifted lift_pose" \
    "~/start_ramp ~/reset_ramp ~/latch" "" managed
  profile torque_predictor "torques" "joint_states hand_pose gravity_ramp sdf_grid" \
    "predict_torques" "" managed
  profile voxelizer "sdf_grid" "grasp_state hand_pose_world object_pose points" "" ""
  profile state_publisher "robot_description /tf /tf_static" \
    "joint_states hand_pose_world object_pose" "" ""
  profile recorder "" "$EPISODE" "" ""
  # bringup: the lifecycle manager and the demo (its calls; it subscribes to what it shows)
  profile tmd_bringup "object_lifted" "$EPISODE" "" \
    "/impedance_setpoint/change_state /impedance_setpoint/get_state /torque_predictor/change_state /torque_predictor/get_state /sim_bridge/load_scenario /sim_bridge/reset /sim_bridge/remove_table /impedance_setpoint/start_ramp /impedance_setpoint/reset_ramp /impedance_setpoint/latch /predict_torques"
  echo '</enclaves></policy>'
} > "$POLICY"

ros2 security create_keystore "$KEYSTORE"
for node in sim_bridge impedance_setpoint torque_predictor voxelizer state_publisher recorder tmd_bringup; do
  ros2 security create_enclave "$KEYSTORE" "/tmd_torque/$node"
done
for node in sim_bridge impedance_setpoint torque_predictor voxelizer state_publisher recorder tmd_bringup; do
  ros2 security create_permission "$KEYSTORE" "/tmd_torque/$node" "$POLICY"
done
cp "$POLICY" "$KEYSTORE/tmd_torque_policy.xml"
cat <<X
sros2_setup: keystore $KEYSTORE with enclaves /tmd_torque/<node> and permissions
($KEYSTORE/tmd_torque_policy.xml). Run every node with
  export ROS_SECURITY_KEYSTORE=$(realpath "$KEYSTORE") ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce
  ros2 run tmd_torque <node> --ros-args --enclave /tmd_torque/<node> ...
A process without a valid enclave then cannot join the domain's secured topics at all.
X
