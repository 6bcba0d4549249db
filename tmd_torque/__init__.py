"""tmd_torque: learning-based real-time grasp torque control for a DLR-Hand-II-class hand.

Layout, one place per section of Winkelbauer, Baeuml, Triebel (torque prediction paper):

- ``tmd_torque.hand``: the hand (Sec. III-A, Fig. 2): description, URDF/MJCF, kinematics, contacts.
- ``tmd_torque.objects``, ``tmd_torque.grasps``: objects and grasps (Sec. IV-B).
- ``tmd_torque.optimizer``: the elastic contact model and torque optimizer (Sec. III, Eqs. 1-6).
- ``tmd_torque.sim``: the MuJoCo simulation of the evaluation protocol (Sec. V-A).
- ``tmd_torque.control``: the impedance set-point law (Eq. 8) and the gravity-estimate ramp (V-D).
- ``tmd_torque.ros``: the thin ROS 2 node glue (message conversion and nodes).
"""

__version__ = "0.1.0"
