"""The node suite: one list used by the bring-up command and by the launch file."""

#: (executable in lib/tmd_torque/, its configuration file in share/tmd_torque/config/).
SUITE: tuple[tuple[str, str], ...] = (
    ("impedance_setpoint", "impedance_setpoint.yaml"),
    ("torque_predictor", "torque_predictor.yaml"),
)
