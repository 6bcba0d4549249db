"""Torque optimizer of the paper, Sec. III (Eqs. 1-6).

- ``model``: the elastic contact model (Eqs. 1-6) and the ``GraspProblem`` type.
- ``solver``: outer CMA-ES over the joint displacements, inner batched Newton for the object
  displacement (Sec. III-B).
- ``convex``: the rigid-contact SOCP, lower bound and cross-check.
- ``fg_max``: the largest holdable gravity magnitude F_g^max (Sec. IV-B).
- ``synthetic``: synthetic grasp problems for tests and benchmarks.
"""
