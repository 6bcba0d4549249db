"""The MuJoCo simulation of the paper's evaluation protocol (Sec. V-A) and F'_g sweep (Sec. V-B).

- ``settings``: ``SimSettings`` (time step, contacts, protocol timings) with the reasons.
- ``scene``: the MJCF scene: removable table, the object as a free body, the mocap hand.
- ``protocol``: approach, closing, Eq. (8) torques, table removal, break test and deviations;
  ``run_grasp`` (one run), ``sweep`` (F'_g) and ``close_and_bound`` (close -> F_g^max -> draw
  F_g, shared with the label generator).
- ``evaluate``: the validation of Sec. V-B/V-C, one runner over a serial or Ray executor
  (``tmd_torque.parallel``); ``results``: its resumable results store; ``report``: statistics,
  by-load table, object-cluster bootstrap, markdown tables; ``figures``: the grasp picture
  (Fig. 1) and the Fig. 5 / Fig. 7 densities.
- torque sources (``source(closed, F_g) -> tau (12,)``): the one registry is
  ``tmd_torque.torques``.
- ``examples``: a hand-made box grasp for tests and benchmarks.
- ``cli``: ``tmd-torque sim run|sweep|evaluate|report``.
"""
