"""Torque optimizer of the paper, Sec. III (Eqs. 1-6).

Maths on a ``GraspProblem`` only (a grasp's problem: ``tmd_torque.grasps.problem``).

- ``model``: the elastic contact model (Eqs. 1-6), the ``GraspProblem`` type and the numpy
  reference of the contact law; ``kernels``: its compiled inner loops (numba).
- ``solver``: outer CMA-ES over the joint displacements, inner batched Newton for the object
  displacement (Sec. III-B); ``SolverOptions(reference=True)`` runs it on the numpy reference.
- ``convex``: the rigid-contact SOCP, lower bound and cross-check.
- ``fg_max``: the largest holdable gravity magnitude F_g^max (Sec. IV-B).
- ``synthetic``: synthetic grasp problems for tests and benchmarks.
"""
