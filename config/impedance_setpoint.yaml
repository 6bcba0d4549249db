# impedance_setpoint: torques -> position set-points q_d = tau / k_p + q_m (paper Eq. 8) and the
# gravity-estimate ramp (Sec. V-D). The parameters, their defaults, ranges and which may change
# while the node is active: tmd_torque/ros/params/impedance_setpoint.yaml; k_p:
# config/shared.yaml. This file only overrides (floats as 1.0, never 1).
/**/impedance_setpoint:
  # nothing overridden: the schema's defaults are this deployment's values, e.g.
  # q_m_mode: latest
  ros__parameters: {}
