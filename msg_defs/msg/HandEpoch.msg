# The hand's restart id: the hand driver (sim_bridge, or a real hand's driver) starts a new epoch
# at every start and every (re)load of a scenario: a hand state that has nothing to do with the
# set-points computed before. Published latched (transient local, depth 1) on `hand_epoch` by the
# hand driver only; impedance_setpoint takes it from the publisher it pinned
# (tmd_torque.ros.pinning) and drops its latched q_m and its ramp when it changes.

std_msgs/Header header           # stamp: when the epoch began (the driver's clock)
string epoch                     # "<boot id>.<load count>": boot id random per driver start
