# impedance_setpoint (tmd_torque.ros.impedance_node): torques -> position set-points
# q_d = clamp(tau) / k_p + q_m (paper Eq. 8) and the gravity-estimate ramp (Sec. V-D).
# A managed node: parameters without read_only/dynamic are set while unconfigured or inactive
# and read at configure. Format: tmd_torque/ros/parameters.py.
impedance_setpoint:
  joint_names:
    type: string_array
    default_value: [f1_j0, f1_j1, f1_j2, f2_j0, f2_j1, f2_j2, f3_j0, f3_j1, f3_j2,
                    f4_j0, f4_j1, f4_j2]
    description: actuated joints, in the order of the position controller's commands
    validation:
      not_empty<>: true
  # not dynamic: it must equal the hand's own stiffness (sim_bridge builds its actuators with
  # it); changed on this side alone every applied torque would scale by k_p_hand / k_p
  # one value for every joint (config/shared.yaml, as sim_bridge) or a list per joint
  k_p_nm_per_rad: {shared: true, type: double_or_double_array}
  tau_min_nm:
    type: double_array
    default_value: [-1.0, -2.0, -1.2, -1.0, -2.0, -1.2, -1.0, -2.0, -1.2, -1.0, -2.0, -1.2]
    description: lower torque limits per joint (N m); can only tighten the hand's limits
    validation:
      bounds<>: TORQUE_LIMIT_NM
  tau_max_nm:
    type: double_array
    default_value: [1.0, 2.0, 1.2, 1.0, 2.0, 1.2, 1.0, 2.0, 1.2, 1.0, 2.0, 1.2]
    description: upper torque limits per joint (N m); can only tighten the hand's limits
    validation:
      bounds<>: TORQUE_LIMIT_NM
  q_m_mode:
    type: string
    default_value: latched
    description: >-
      q_m of Eq. (8): latched (at the first torques after activation, ramp start or ~/latch,
      as the paper sets q_d from the closed grasp) or latest (every message: pure torque
      control, for comparison)
    validation:
      one_of<>: [latched, latest]
  max_torque_age_s:
    type: double
    default_value: 0.25
    description: torque messages older than this are rejected (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  max_joint_state_age_s:
    type: double
    default_value: 0.1
    description: no set-point while the latest joint state is older than this (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  torque_reject_factor:
    type: double
    default_value: 10.0
    description: torques above this multiple of their limit are rejected, not clamped
    validation:
      bounds<>: TORQUE_REJECT_FACTOR_RANGE
    dynamic: true
  ramp:
    f_g_start_n:
      type: double
      default_value: 0.5
      description: first gravity estimate (N); at most ramp.f_g_max_n
      validation:
        bounds<>: RAMP_FORCE_N
    f_g_max_n:
      type: double
      default_value: 20.0
      description: the estimate never exceeds this (N; the network's training data covers 20)
      validation:
        bounds<>: RAMP_FORCE_N
    rate_n_per_s:
      type: double
      default_value: 2.0
      description: ramp rate (N/s); a change applies from the next ramp update
      validation:
        bounds<>: RAMP_RATE_N_PER_S
      dynamic: true
    lift_height_threshold_m:
      type: double
      default_value: 0.005
      description: measured rise that counts as lifted (m)
      validation:
        bounds<>: THRESHOLD_M
      dynamic: true
    publish_rate_hz:
      type: double
      default_value: 50.0
      description: rate of the ramp update and the gravity_ramp topic (Hz)
      validation:
        bounds<>: RATE_HZ
      dynamic: true
    auto_start:
      type: bool
      default_value: false
      description: start the ramp at the first activation after configure (else ~/start_ramp)
    wait_for_torques:
      type: bool
      default_value: true
      description: >-
        the ramp's time counts only while set-points are sent from torques at most
        max_torque_age_s old (its estimate acts on the hand): it holds until the first torques
        and while they stop; false: it rises from ~/start_ramp whatever the hand applies
  pin_publishers:
    type: bool
    default_value: true
    description: >-
      take torques, joint_states, hand_epoch and lift_pose only from the publisher pinned on
      each topic (tmd_torque.ros.pinning; the pins are made at configure)
