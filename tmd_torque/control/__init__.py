"""Joint-level control laws of the paper: the impedance set-point (Sec. IV-C, Eq. 8),
the gravity-estimate ramp for objects of unknown mass (Sec. V-D). The torque predictors and the
heuristic baselines (Sec. V-A) live in ``tmd_torque.torques``."""
