"""Grasps (paper Sec. IV-B): the grasp file format, grasp contacts (< 0.25 mm), the sampler.

- ``format``: ``Grasp`` (pose T_object_hand, q, approach direction, group, score) and the
  versioned JSON file (``save_grasps`` / ``load_grasps``, docs/GRASP_FORMAT.md).
- ``contacts``: ``grasp_contacts``: the hand's potential contact points within 0.25 mm of the
  object, with the object's outward normals, the contact Jacobian and gravity in the hand frame.
- ``problem``: the optimizer's ``GraspProblem`` of a grasp or of its contacts.
- ``sampler``: ``sample_grasps``, a stand-in for the paper's grasp network (MuJoCo closing).
"""

from tmd_torque.grasps.contacts import GraspContacts, grasp_contacts
from tmd_torque.grasps.format import Grasp, load_grasps, save_grasps

__all__ = ["Grasp", "GraspContacts", "grasp_contacts", "load_grasps", "save_grasps"]
