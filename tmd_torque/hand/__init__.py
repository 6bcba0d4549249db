"""The hand (paper Sec. III-A, Fig. 2): one description, its URDF/MJCF, kinematics, contacts.

- ``description``: the DLR-Hand-II-class hand as dataclasses, joint names, ranges, torque
  limits and the 16x12 coupling matrix C (q_16 = C q_12, J_act = J_16 C).
- ``urdf``: the URDF (Pinocchio's model), ``mjcf``: the MuJoCo model, both from the description.
- ``contact_points``: the fixed set of potential contact points of Fig. 2.
- ``kinematics``: Pinocchio forward kinematics, contact Jacobians, the grasp matrix G.
- ``friction``: the simulated friction per link and the planned (conservative) friction per contact.
"""
