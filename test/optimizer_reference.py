"""An independent per-contact evaluation of the elastic contact model (Eqs. 3-5), shared by the
optimizer tests: explicit cross products and one contact at a time, no code from
``tmd_torque.optimizer.model``."""

import numpy as np


def reference_forces(pb, dq, dx):
    """Eqs. (3)-(5) per contact with explicit cross products (independent of ``model``)."""
    out = np.zeros((pb.n_contacts, 3))
    mu = np.broadcast_to(np.asarray(pb.mu, dtype=float), (pb.n_contacts,))
    for i in range(pb.n_contacts):
        r = pb.p_contact_hand_m[i] - pb.com_hand_m
        d = dx[:3] + np.cross(dx[3:], r) - pb.J_hand[3 * i:3 * i + 3] @ dq
        n = pb.n_contact_hand[i]
        delta = n @ d
        if delta <= 0:
            continue
        dt = d - delta * n
        if np.linalg.norm(dt) <= mu[i] * delta:
            out[i] = -pb.k_n_per_m * d
        else:
            out[i] = -pb.k_n_per_m * (delta * n + mu[i] * delta * dt
                                      / np.linalg.norm(dt))
    return out
