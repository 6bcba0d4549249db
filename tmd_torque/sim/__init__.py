"""The MuJoCo simulation of the paper's evaluation protocol (Sec. V-A) and F'_g sweep (Sec. V-B).

- ``settings``: ``SimSettings`` (time step, contacts, protocol timings) with the reasons.
- ``scene``: the MJCF scene: removable table, the object as a free body, the mocap hand.
- ``protocol``: approach, closing, Eq. (8) torques, table removal, break test and deviations;
  ``run_grasp`` (one run) and ``sweep`` (F'_g).
- torque sources (``source(closed, F_g) -> tau (12,)``): the one registry is
  ``tmd_torque.torques``.
- ``examples``: a hand-made box grasp for tests and benchmarks.
- ``cli``: ``tmd-torque sim run|sweep``.
"""
