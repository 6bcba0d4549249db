"""The torque network F: {o, h, q, F_g} -> tau of Eq. (7) (paper Sec. IV-A, Fig. 3).

    z      = E(o)                                  object encoder, o = 48^3 SDF in the hand frame
    x      = [(g_hand, p_O_hand, q, F_g) - mu] / sigma   standardised with training statistics
    tau    = F_g * H([z, x])                       head; the network predicts the normalised
                                                   torque vector tau / F_g (Sec. IV-A)

Inputs and frames
-----------------
* o: the SDF grid of ``tmd_torque.perception.sdf_grid.DEFAULT_GRID`` (48^3 voxels of 5 mm in the
  hand (palm) frame, clipped to +-30 mm), fed as d / truncation in [-1, 1], (B, 1, 48, 48, 48).
* h, the hand pose in the object frame (paper: position + quaternion). The quaternion's sign
  ambiguity (q and -q are one rotation) is avoided by not feeding a quaternion: ``pose_features``
  gives g_hand = R_OH^T (0, 0, -1), the direction of gravity in the hand frame (gravity is -z of
  the object frame, as in the optimizer), and p_O_hand = -R_OH^T p_OH, the object frame's origin
  (its bottom centre) in the hand frame. These six numbers are a unique, continuous function of
  h and determine it up to a rotation about the object's vertical axis, to which the physics of
  the grasp is invariant (the object's SDF is already given in the hand frame): a choice made so
  that the network does not have to learn that invariance from data.
* q: the 12 actuated joint angles (rad, ``ACTUATED_JOINT_NAMES`` order); F_g: the gravity
  magnitude (N).

Configurations (``CONFIGS``)
----------------------------
* ``paper``: four 3x3x3 convolutions (stride 1) each followed by 2x2x2 max pooling (48 -> 3),
  channels 8-16-32-64, flattened and mapped to 512 features; a head of four fully connected layers
  of 1024 (the paper's Fig. 3 with the channel widths that ENVIRONMENT.md measured).
* ``cpu``: the same depth with strided convolutions instead of convolution + pooling (the stride
  does the pooling: 64x fewer multiply-adds in the first layer), 512 features, head 3 x 512. Shaped
  for the < 2 ms budget of the 2-core CPU; the accuracy/latency comparison is in
  docs/EVALUATION.md ("Latency").
* ``cpu-contact``: ``cpu`` plus the contact features phi(o, q) (``contact_features``: the grid
  sampled at the hand's 1027 potential contact points placed by forward kinematics, per-link
  summaries and the links' contact Jacobians), which enter the head through a 256-wide layer.
  phi is a fixed function of the same inputs o and q, so the network is still F(o, h, q, F_g)
  of Eq. (7); it spares the network learning the hand's kinematics and the contact test from
  data (docs/EVALUATION.md: the measured effect).
* ``cpu-contact-force``: ``cpu-contact`` whose head also predicts a force f_l (3 numbers,
  per unit load) for each of the 13 links and adds their statics sum_l J_l^T f_l to its 12
  outputs (J_l: the link's contact Jacobian from phi, 0 for a link far from the object), i.e.
  tau / F_g = r + sum_l J_l^T f_l: the torques are mostly those of forces at the contacts.

The split ``encoder`` / ``head`` lets the node run the encoder once per grid and only the head
per (h, q, F_g) (``tmd_torque.network.runtime``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

# the width of the contact features phi, the links that carry contact points and where the gated
# link Jacobians start in phi (``contact_features``: the layout is written there)
from tmd_torque.network.contact_features import JAC_START, N_CONTACT, N_LINKS

#: grid shape and truncation (m) the network is built for (DEFAULT_GRID)
GRID_SHAPE = (48, 48, 48)
TRUNCATION_M = 0.030
#: width of the standardised non-grid input x
N_POSE = 6
N_JOINTS = 12
N_X = N_POSE + N_JOINTS + 1


@dataclass(frozen=True)
class NetConfig:
    """Architecture (module docstring)."""

    name: str = "cpu"
    channels: tuple[int, ...] = (8, 16, 32, 64)
    conv_stride: int = 2
    pool: bool = False
    feature_dim: int = 512
    head_width: int = 512
    head_layers: int = 3
    #: width of the contact-feature layer C (0: no contact features, the paper's inputs only)
    contact_dim: int = 0
    #: with contact features: the head predicts, besides tau / F_g, a force f_l per link and
    #: adds sum_l J_l^T f_l (``contact_features``: the gated link Jacobians in phi)
    force_head: bool = False
    #: dropout probability after each hidden ReLU of the head (and after C); a training-time
    #: regulariser only: identity in eval mode, so inference is unchanged and 0 builds no module
    dropout: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        if len(self.channels) != 4 or min(self.channels) < 1:
            raise ValueError("NetConfig.channels must be four positive widths")
        if self.conv_stride not in (1, 2) or (self.conv_stride == 1) != bool(self.pool):
            raise ValueError("use stride-2 convolutions or stride-1 convolutions with pooling")
        if self.feature_dim < 1 or self.head_width < 1 or self.head_layers < 1:
            raise ValueError("feature_dim, head_width and head_layers must be >= 1")
        if self.contact_dim < 0:
            raise ValueError("contact_dim must be >= 0")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError("dropout must be in [0, 1)")
        if self.force_head and not self.contact_dim:
            raise ValueError("force_head needs contact features (contact_dim > 0)")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @staticmethod
    def from_dict(d: dict) -> NetConfig:
        return NetConfig(**{**d, "channels": tuple(d["channels"])})


CONFIGS = {
    "cpu": NetConfig(),
    "paper": NetConfig(name="paper", conv_stride=1, pool=True, head_width=1024, head_layers=4),
    "cpu-contact": NetConfig(name="cpu-contact", contact_dim=256),
    "cpu-contact-force": NetConfig(name="cpu-contact-force", contact_dim=256, force_head=True),
}


def pose_features(p_object_hand_m, quat_xyzw_object_hand) -> np.ndarray:
    """(..., 6) [g_hand, p_O_hand] of hand poses in the object frame (module docstring)."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(p_object_hand_m, dtype=np.float64)
    R = Rotation.from_quat(np.asarray(quat_xyzw_object_hand, dtype=np.float64)).as_matrix()
    Rt = np.swapaxes(R, -1, -2)
    g = Rt @ np.array([0.0, 0.0, -1.0])
    o = -np.einsum("...ij,...j->...i", Rt, p)
    return np.concatenate([g, o], axis=-1)


def pose_features_one(p_object_hand_m, quat_xyzw_object_hand) -> np.ndarray:
    """(6,) ``pose_features`` of one hand pose, with R(quat) written out (the formula of
    scipy's ``Rotation.as_matrix`` for the normalised quaternion (x, y, z, w)):

        g_hand = R^T (0, 0, -1) = -(R_20, R_21, R_22),   p_O_hand = -R^T p

    the per-step path of the predictor (scipy's Rotation costs ~0.1 ms a call there); equal to
    ``pose_features`` up to float64 rounding (a test compares them)."""
    p = np.asarray(p_object_hand_m, dtype=np.float64).reshape(3)
    x, y, z, w = np.asarray(quat_xyzw_object_hand, dtype=np.float64).reshape(4)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"not a rotation quaternion: {(x, y, z, w)}")
    x, y, z, w = x / n, y / n, z / n, w / n
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    R = np.array([[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
                  [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
                  [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2]])
    return np.concatenate([-R[2], -(R.T @ p)])


class Encoder(nn.Module):
    """E: (B, 1, 48, 48, 48) SDF / truncation -> (B, feature_dim)."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        layers: list[nn.Module] = []
        c_in, n = 1, GRID_SHAPE[0]
        for c in cfg.channels:
            layers += [nn.Conv3d(c_in, c, 3, stride=cfg.conv_stride, padding=1), nn.ReLU()]
            if cfg.pool:
                layers.append(nn.MaxPool3d(2))
            c_in, n = c, n // 2
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(c_in * n ** 3, cfg.feature_dim),
                                nn.ReLU())

    def forward(self, sdf: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(sdf))


class Head(nn.Module):
    """H: ([z, x_raw] or [z, x_raw, C(phi)]) -> tau (N m); standardises x inside (buffers) and
    multiplies by F_g. With ``contact_dim`` > 0 the contact features phi (N_CONTACT,
    ``contact_features``) enter through C = ReLU(W_c phi + b_c), ``contact_dim`` wide."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.register_buffer("x_mean", torch.zeros(N_X))
        self.register_buffer("x_std", torch.ones(N_X))
        self.contact: nn.Module | None = None
        def drop() -> list[nn.Module]:  # after each hidden ReLU; none for dropout 0
            return [nn.Dropout(cfg.dropout)] if cfg.dropout > 0 else []

        if cfg.contact_dim:
            self.contact = nn.Sequential(nn.Linear(N_CONTACT, cfg.contact_dim), nn.ReLU(),
                                         *drop())
        layers: list[nn.Module] = []
        w_in = cfg.feature_dim + N_X + cfg.contact_dim
        for _ in range(cfg.head_layers):
            layers += [nn.Linear(w_in, cfg.head_width), nn.ReLU(), *drop()]
            w_in = cfg.head_width
        self.force_head = bool(cfg.force_head)
        layers.append(nn.Linear(w_in, N_JOINTS + (3 * N_LINKS if self.force_head else 0)))
        self.mlp = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor, x_raw: torch.Tensor,
                phi: torch.Tensor | None = None) -> torch.Tensor:
        x = (x_raw - self.x_mean) / self.x_std
        f_g = x_raw[:, -1:]
        parts = [z, x]
        if self.contact is not None:
            if phi is None:
                raise ValueError("this head needs the contact features phi")
            parts.append(self.contact(phi))
        out = self.mlp(torch.cat(parts, dim=1))
        if not self.force_head:
            return f_g * out
        f = out[:, N_JOINTS:].reshape(-1, N_LINKS, 3, 1)
        jac = phi[:, JAC_START:].reshape(-1, N_LINKS, 3, N_JOINTS)
        return f_g * (out[:, :N_JOINTS] + (f * jac).sum(dim=(1, 2)))


class TorqueNet(nn.Module):
    """Encoder + head; ``forward(sdf, x_raw[, phi])`` with x_raw = [pose_features, q, F_g]
    (B, 19) and, for ``contact_dim`` > 0, phi the contact features (B, N_CONTACT)."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.head = Head(cfg)

    @property
    def uses_contacts(self) -> bool:
        return self.cfg.contact_dim > 0

    def forward(self, sdf: torch.Tensor, x_raw: torch.Tensor,
                phi: torch.Tensor | None = None) -> torch.Tensor:
        return self.head(self.encoder(sdf), x_raw, phi)

    def set_normalisation(self, mean, std) -> None:
        std = np.maximum(np.asarray(std, dtype=np.float64), 1e-6)
        self.head.x_mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float32))
        self.head.x_std.copy_(torch.as_tensor(std, dtype=torch.float32))


def make_x(pose_feat, q_rad, f_g_n) -> np.ndarray:
    """(B, 19) float32 raw head input from (B, 6) pose features, (B, 12) q and (B,) F_g."""
    pf = np.atleast_2d(np.asarray(pose_feat, dtype=np.float64))
    q = np.atleast_2d(np.asarray(q_rad, dtype=np.float64))
    f = np.asarray(f_g_n, dtype=np.float64).reshape(-1, 1)
    return np.concatenate([pf, q, f], axis=1).astype(np.float32)


def n_parameters(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def flops_encoder(cfg: NetConfig) -> float:
    """Multiply-adds x 2 of the encoder at batch 1 (convolutions and its linear layer)."""
    total, c_in, n = 0.0, 1, GRID_SHAPE[0]
    for c in cfg.channels:
        n_out = n // cfg.conv_stride
        total += 2.0 * n_out ** 3 * c * c_in * 27
        n = n_out // (2 if cfg.pool else 1)
        c_in = c
    return total + 2.0 * c_in * n ** 3 * cfg.feature_dim
