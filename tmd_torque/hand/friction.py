"""Friction of the hand's contacts (paper Sec. III-A: "a conservative friction coefficient that
covers all our scenarios"), in one place for the sampler, the ground truth and the simulation.

Simulated friction per link (``contact_friction``): the silicone fingertips carry
``HandDescription.tip_friction`` = 0.9, every other link and the palm ``link_friction`` = 0.09
(the values of ``hand/mjcf.py``).

Planned friction per contact (``contact_mu``): the simulated friction of the link that carries
the contact, times the conservative factor ``FRICTION_SAFETY_FACTOR`` = 0.8:

    mu_i = 0.8 mu_sim(link_i)     (0.72 on fingertips, 0.072 elsewhere).

Why 0.8: the optimizer's contacts are the hand's potential contact points with the normal of the
closest object point, not MuJoCo's contacts; a force planned on the boundary of the planned cone
stays inside the simulated cone for a normal error of up to atan(0.9) - atan(0.72) = 6.2 deg on a
fingertip (1.0 deg on a hard link, where the planned tangential forces are small anyway), and the
soft contacts of the simulation creep slightly below the nominal friction limit.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.hand.description import HandDescription, default_hand

#: Conservative factor on the simulated per-link friction (module docstring).
FRICTION_SAFETY_FACTOR = 0.8


def contact_friction(hand: HandDescription, link_names) -> np.ndarray:
    """Simulated friction coefficient per contact: fingertip links ``tip_friction``, others
    ``link_friction`` (the hand MJCF's values)."""
    tips = {lk.name for lk in hand.links if lk.is_fingertip}
    return np.array([hand.tip_friction if n in tips else hand.link_friction for n in link_names])


def contact_mu(link_names, hand: HandDescription | None = None,
               factor: float = FRICTION_SAFETY_FACTOR) -> np.ndarray:
    """(N,) planned friction per contact: ``factor`` x the hand's friction of its link."""
    f = float(factor)
    if not (np.isfinite(f) and 0.0 < f <= 1.0):
        raise ValueError(f"friction factor must lie in (0, 1], got {factor!r}")
    hand = default_hand() if hand is None else hand
    return f * contact_friction(hand, tuple(link_names)).astype(float).reshape(-1)
