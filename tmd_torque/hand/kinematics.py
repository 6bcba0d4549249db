"""Hand kinematics with Pinocchio: link poses, contact points, contact Jacobian, grasp matrix.

Maths (paper Sec. III, Eqs. 1-6 use these quantities)
-----------------------------------------------------
Coupling: q_16 = C q_12 (``description.coupling_matrix``). Forward kinematics gives for every
link l its pose T_hand_l = (R_l, p_l) in the hand (= palm) frame; a potential contact point i
on link l(i) with link-frame position r_i and normal m_i is, in the hand frame,

    p_i = R_l r_i + p_l,        n_i = R_l m_i.                                  (FK)

Its linear velocity is v_i = v_l + omega_l x (p_i - p_l). With the frame Jacobian of link l
in the hand-aligned frame at the link origin, J_l = [J_v; J_w] (6 x 16, Pinocchio's
LOCAL_WORLD_ALIGNED), the point Jacobian w.r.t. the 12 actuated joint velocities is

    J_i = (J_v - [p_i - p_l]_x J_w) C        (3 x 12),                          (J)

stacked for the N requested points to the (3N x 12) contact Jacobian J, so that the contact
forces f (3N) map to actuated joint torques tau = J^T f (tau_j2 = tau_j2 + tau_j3 via C).
The grasp matrix maps the contact forces to the object wrench about its centre of mass c,

    G f = [sum_i f_i ; sum_i (p_i - c) x f_i],   G = [[I_3 ...], [[p_i - c]_x ...]] (6 x 3N). (G)

Vectorised: FK / Jacobians are computed once per link (13 links carry points), then every
point is transformed with one batched ``einsum``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tmd_torque.hand.contact_points import ContactPointSet, potential_contact_points
from tmd_torque.hand.description import (
    JOINT_NAMES,
    HandDescription,
    actuated_to_full,
    check_q12,
    coupling_matrix,
    default_hand,
)
from tmd_torque.hand.urdf import hand_urdf


def skew(v: np.ndarray) -> np.ndarray:
    """[v]_x for v of shape (..., 3): returns (..., 3, 3) with [v]_x w = v x w."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


class HandKinematics:
    """Pinocchio model of ``hand`` (from ``hand_urdf``) plus its potential contact points.

    Not thread-safe (one Pinocchio ``Data`` per instance); make one instance per thread.
    """

    def __init__(
        self, hand: HandDescription | None = None, contact_points: ContactPointSet | None = None
    ) -> None:
        self.hand = default_hand() if hand is None else hand
        self.model = pin.buildModelFromXML(hand_urdf(self.hand))
        self.data = self.model.createData()
        self.contact_points = (
            potential_contact_points(self.hand) if contact_points is None else contact_points
        )
        self.C = coupling_matrix()
        # Pinocchio's q / v index of each of our 16 joints (JOINT_NAMES order)
        idx_q, idx_v = [], []
        for name in JOINT_NAMES:
            if not self.model.existJointName(name):
                raise ValueError(f"joint {name!r} missing from the URDF model")
            jid = self.model.getJointId(name)
            idx_q.append(self.model.joints[jid].idx_q)
            idx_v.append(self.model.joints[jid].idx_v)
        self._idx_q = np.array(idx_q)
        self._idx_v = np.array(idx_v)
        # C with rows in Pinocchio's velocity order: qdot_pin = C_pin qdot_12
        self._C_pin = np.zeros((self.model.nv, self.C.shape[1]))
        self._C_pin[self._idx_v] = self.C
        self.frame_names: tuple[str, ...] = (
            (self.hand.palm.name,)
            + tuple(lk.name for lk in self.hand.links)
            + tuple(f.tip_name for f in self.hand.fingers)
        )
        self._frame_id = {}
        for name in self.frame_names:
            fid = self.model.getFrameId(name, pin.BODY)
            if fid >= self.model.nframes:
                raise ValueError(f"frame {name!r} missing from the URDF model")
            self._frame_id[name] = fid
        unknown = set(self.contact_points.link_names) - set(self._frame_id)
        if unknown:
            raise ValueError(f"contact points on unknown links {sorted(unknown)}")
        self._cp_frame_ids: list[int] = [
            self._frame_id[n] for n in self.contact_points.link_names
        ]

    # --- forward kinematics -----------------------------------------------------------------
    def _q_pin(self, q12) -> np.ndarray:
        q12 = check_q12(q12)
        q = np.zeros(self.model.nq)
        q[self._idx_q] = actuated_to_full(q12)
        return q

    def _fk(self, q12) -> None:
        pin.framesForwardKinematics(self.model, self.data, self._q_pin(q12))

    def link_poses(self, q12) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """name -> (R_hand_link (3, 3), p_hand_link_m (3,)) for the palm, the 16 links and the
        4 fingertip frames ``f{i}_tip`` (fingertip sphere centre)."""
        self._fk(q12)
        out = {}
        for name, fid in self._frame_id.items():
            M = self.data.oMf[fid]
            out[name] = (np.array(M.rotation), np.array(M.translation))
        return out

    def _cp_link_frames(self) -> tuple[np.ndarray, np.ndarray]:
        R = np.stack([self.data.oMf[f].rotation for f in self._cp_frame_ids])
        p = np.stack([self.data.oMf[f].translation for f in self._cp_frame_ids])
        return R, p

    def contact_points_hand(self, q12) -> tuple[np.ndarray, np.ndarray]:
        """(p_hand_m (P, 3), n_hand (P, 3)) of all potential contact points, Eq. (FK)."""
        self._fk(q12)
        R, p = self._cp_link_frames()
        cp = self.contact_points
        R_pt = R[cp.link_index]
        p_hand_m = np.einsum("pij,pj->pi", R_pt, cp.p_link_m) + p[cp.link_index]
        n_hand = np.einsum("pij,pj->pi", R_pt, cp.n_link)
        return p_hand_m, n_hand

    def contact_jacobian(self, q12, point_indices) -> np.ndarray:
        """J (3N x 12), Eq. (J): rows 3k..3k+2 = d p_hand(point_indices[k]) / d q_12."""
        idx = np.asarray(point_indices)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise ValueError("point_indices must be a 1-D integer array")
        if idx.size and (idx.min() < 0 or idx.max() >= len(self.contact_points)):
            raise ValueError(f"point_indices out of range [0, {len(self.contact_points)})")
        q = self._q_pin(q12)
        if idx.size == 0:
            return np.zeros((0, self.C.shape[1]))
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        cp = self.contact_points
        links = cp.link_index[idx]
        used = np.unique(links)
        J6 = np.zeros((len(cp.link_names), 6, self.C.shape[1]))
        for li in used:  # one frame Jacobian per link, then all its points at once
            Jf = pin.getFrameJacobian(
                self.model, self.data, self._cp_frame_ids[li], pin.LOCAL_WORLD_ALIGNED
            )
            J6[li] = Jf @ self._C_pin
        R, p = self._cp_link_frames()
        r_m = np.einsum("pij,pj->pi", R[links], cp.p_link_m[idx])  # p_i - p_l, hand frame
        Jv, Jw = J6[links, :3], J6[links, 3:]
        J = Jv - skew(r_m) @ Jw
        return J.reshape(-1, self.C.shape[1])


    def contact_link_jacobians(self, q12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One Pinocchio pass for the links that carry contact points (``contact_points.
        link_names`` order): (R_hand_link (L, 3, 3), p_hand_link_m (L, 3), J6 (L, 6, 12)) with
        J6 the frame Jacobian (LOCAL_WORLD_ALIGNED, linear rows first, coupling folded in). A
        point p rigidly on link l has J = J6[l, :3] - [p - p_l]x J6[l, 3:] (Eq. (J), as
        ``contact_jacobian``)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, self._q_pin(q12))
        pin.updateFramePlacements(model, data)
        L = len(self._cp_frame_ids)
        R, p, J = np.empty((L, 3, 3)), np.empty((L, 3)), np.empty((L, 6, model.nv))
        for k, f in enumerate(self._cp_frame_ids):
            M = data.oMf[f]
            R[k], p[k] = M.rotation, M.translation
            J[k] = pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
        return R, p, J @ self._C_pin

    def has_link(self, name: str) -> bool:
        """Whether ``name`` is a link frame of the model (palm, f{i}_l{k}, f{i}_tip)."""
        return name in self._frame_id

    def point_jacobian(self, q12, link_names, p_hand_m) -> np.ndarray:
        """J (3N x 12) of arbitrary points rigidly attached to named links, given in the hand
        frame at q12 (e.g. MuJoCo's own contact points): J_k = Jv_l - [p_k - p_l]x Jw_l with the
        link frame Jacobian (LOCAL_WORLD_ALIGNED) and the coupling folded in."""
        p = np.asarray(p_hand_m, dtype=float).reshape(-1, 3)
        names = list(link_names)
        if len(names) != len(p) or not np.all(np.isfinite(p)):
            raise ValueError("need one finite point per link name")
        unknown = [n for n in names if n not in self._frame_id]
        if unknown:
            raise ValueError(f"unknown links {unknown}")
        J = np.zeros((3 * len(p), self.C.shape[1]))
        if not names:
            return J
        pin.computeJointJacobians(self.model, self.data, self._q_pin(q12))
        pin.updateFramePlacements(self.model, self.data)
        for k, name in enumerate(names):
            fid = self._frame_id[name]
            Jf = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
            Jf = Jf @ self._C_pin
            r = p[k] - np.asarray(self.data.oMf[fid].translation)
            J[3 * k:3 * k + 3] = Jf[:3] - skew(r) @ Jf[3:]
        return J


def grasp_matrix(p_contacts_m, com_m) -> np.ndarray:
    """G (6 x 3N), Eq. (G): G f = [sum f_i; sum (p_i - com) x f_i], all in one frame."""
    p = np.asarray(p_contacts_m, dtype=float)
    c = np.asarray(com_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p_contacts_m must have shape (N, 3), got {p.shape}")
    if c.shape != (3,):
        raise ValueError(f"com_m must have shape (3,), got {c.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(c))):
        raise ValueError("p_contacts_m / com_m contain NaN or inf")
    n = p.shape[0]
    G = np.zeros((6, 3 * n))
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    G[:3] = eye.transpose(1, 0, 2).reshape(3, 3 * n)
    G[3:] = skew(p - c).transpose(1, 0, 2).reshape(3, 3 * n)
    return G
