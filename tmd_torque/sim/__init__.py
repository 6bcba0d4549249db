"""The MuJoCo simulation of the paper's evaluation protocol (Sec. V-A) and F'_g sweep (Sec. V-B).

- ``settings``: ``SimSettings`` (time step, contacts, protocol timings) with the reasons.
- ``scene``: the MJCF scene: removable table, the object as a free body, the mocap hand.
- ``protocol``: approach, closing, Eq. (8) torques, table removal, break test and deviations;
  ``run_grasp`` (one run) and ``sweep`` (F'_g).
- ``torque_sources``: compatibility re-export of ``tmd_torque.torques`` (``source(closed, F_g)
  -> tau (12,)``: the one registry of torque sources, the adapter, the baselines).
- ``examples``: a hand-made box grasp for tests and benchmarks.
- ``cli``: ``tmd-torque sim run|sweep``.
"""
