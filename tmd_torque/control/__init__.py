"""Joint-level control laws of the paper: the impedance set-point (Sec. IV-C, Eq. 8),
the gravity-estimate ramp for objects of unknown mass (Sec. V-D) and the heuristic baselines
(Sec. V-A)."""
