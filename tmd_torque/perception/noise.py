"""A sensor-noise model of the network's inputs: depth camera, segmentation, calibration, encoders.

The simulation hands the torque sources the exact state of the closed grasp. A robot sees it
through sensors; ``SensorNoise`` perturbs what the perception-driven sources (the network on the
exact SDF and on the completed single view) are given, one named level at a time
(``LEVELS``: ``none``, ``nominal``, ``high``). Every draw comes from generators seeded per grasp
(``generators(seed)``), so a noisy evaluation is as deterministic as a clean one.

1. Depth camera, axial noise growing with distance (Nguyen, Izadi, Lovell, "Modeling Kinect
   sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012: the axial model
   fitted for 10 deg <= theta <= 60 deg between the ray and the surface normal, and the lateral
   one; the synthetic view is at ~0.5 m): per pixel with a return at camera-frame depth z (m),

       z' = z + eps_z,      eps_z ~ N(0, sigma_z(z)^2),
       sigma_z(z) = s (a + b (z - z_0)^2),   a = 0.0012 m, b = 0.0019 m^-1, z_0 = 0.4 m
                                               (Nguyen et al.: 0.0012 + 0.0019 (z - 0.4)^2 m),

   and lateral noise sigma_L = s_L * 0.8 px (Nguyen et al.: 0.8 px + 0.035 theta / (pi/2 -
   theta) px; the angle term is left out) at the depth-edge pixels of item 2 that are
   kept (Nguyen et al. measure it as the scatter of a surface's edge; inside a surface a
   sideways shift at the same depth would lift points off it): a pixel offset (du, dv) ~
   N(0, sigma_L^2 I) of the ray, the point re-cast as x' = c + z' R d(r + dv, c + du) with
   d(r, c) the pixel ray of ``depth_view`` (camera z component 1). At 0.54 m: sigma_z =
   1.24 mm; 0.8 px is ~2 mm for the 40 deg, 160 px view.
2. Missing pixels at depth edges (the mixed-depth pixels a structured-light or stereo camera
   invalidates): a pixel with a return is an edge pixel if a pixel of its 8-neighbourhood (in
   the image) has no return or a (clean) depth that differs by more than ``edge_jump_m``; edge
   pixels are dropped with probability ``edge_dropout_p``; no other pixel is.
3. Mask bleed (a segmentation a pixel or two off): the object mask M (pixels that see the
   object, not the table) becomes M dilated by k pixels (k > 0: table pixels around the object
   leak into the object's cloud) or eroded by -k (k < 0: object pixels are lost to the
   background), 8-connected, with k ~ U{-K, ..., K}, K = ``mask_bleed_px``, one k per view.
   Pixels without a return never join the mask. In the noisy view ``on_table`` means "not in
   the object mask" (the free-space points of the completion).
4. Hand-pose calibration error (the camera-to-hand transform, or the arm's kinematics that
   place the camera's object in the palm frame): the object's pose in the hand frame is
   perturbed as

       T_hand_object' = dT T_hand_object,   dT = (Exp([dtheta]x), dt),
       dt ~ N(0, sigma_t^2 I_3),   dtheta ~ N(0, sigma_r^2 I_3) (rotation vector, hand frame);

   both the grid (the SDF placed at T_hand_object') and the hand pose the network is told
   (T_object_hand' = T_hand_object'^-1) use it. RMS norms: sqrt(3) sigma_t, sqrt(3) sigma_r.
5. Joint-encoder noise: q' = q + N(0, sigma_q^2 I_12) (rad), what the network is given as q
   (and so its contact features, which it computes from q). The grid lies in the palm frame,
   which the finger encoders do not move; the arm's part is item 4.

Levels (``LEVELS``): ``nominal`` is the camera model with the cited parameters (s = s_L = 1)
and, as engineering choices of typical magnitude (no datasheet behind them), an edge
threshold of 20 mm dropped at p = 0.5, K = 1 px, sigma_t = 2 mm and sigma_r = 0.6 deg per axis
(RMS 3.5 mm / 1.0 deg: "a few mm and about a degree") and sigma_q = 0.5 deg; ``high`` doubles
every sigma, K = 2 px and p = 0.8.

Which sources see which noise (``sim.evaluate``; docs/SENSOR_NOISE.md): the network sources get
items 4-5, ``network_observed`` also items 1-3 (its single view is rendered and completed anew
per grasp). The optimizer is the ground truth: an oracle on the exact state (a realistic
optimizer would need the contact set, which a 0.5 deg encoder error changes at the 0.25 mm
contact threshold); the baselines read nothing but F_g.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

#: Stream of the evaluation's per-grasp seeds (``default_rng([seed, index, NOISE_STREAM, k])``,
#: k = ``COMPONENTS``): after F_g^max's ([seed, index]) and F_g's ([seed, index, 1])
NOISE_STREAM = 2
COMPONENTS = {"pose": 0, "joints": 1, "depth": 2}


@dataclass(frozen=True)
class SensorNoise:
    """The parameters of the model (module docstring). Lengths in m, angles in deg.

    Attributes:
        level: the level's name (``LEVELS``).
        depth_a_m, depth_b_per_m, depth_z0_m: sigma_z(z) = depth_scale (a + b (z - z0)^2)
            (Nguyen et al. 2012: 0.0012 m, 0.0019 m^-1, 0.4 m).
        depth_scale: s of item 1 (0: no axial noise).
        lateral_px: sigma_L (px) of item 1 (Nguyen et al.: 0.8 px; 0: none).
        edge_jump_m, edge_dropout_p: item 2.
        mask_bleed_px: K of item 3.
        pose_trans_m, pose_rot_deg: sigma_t, sigma_r of item 4 (per axis).
        joint_deg: sigma_q of item 5.
    """

    level: str = "none"
    depth_a_m: float = 0.0012
    depth_b_per_m: float = 0.0019
    depth_z0_m: float = 0.4
    depth_scale: float = 0.0
    lateral_px: float = 0.0
    edge_jump_m: float = 0.02
    edge_dropout_p: float = 0.0
    mask_bleed_px: int = 0
    pose_trans_m: float = 0.0
    pose_rot_deg: float = 0.0
    joint_deg: float = 0.0

    def __post_init__(self):
        for name in ("depth_a_m", "depth_b_per_m", "depth_z0_m", "depth_scale", "lateral_px",
                     "edge_jump_m", "pose_trans_m", "pose_rot_deg", "joint_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorNoise.{name} must be a finite number >= 0, got {v!r}")
        if not 0.0 <= self.edge_dropout_p <= 1.0:
            raise ValueError(f"SensorNoise.edge_dropout_p must be in [0, 1], "
                             f"got {self.edge_dropout_p!r}")
        if not (isinstance(self.mask_bleed_px, int) and 0 <= self.mask_bleed_px <= 8):
            raise ValueError(f"SensorNoise.mask_bleed_px must be an integer in 0..8, "
                             f"got {self.mask_bleed_px!r}")

    @classmethod
    def from_level(cls, level: str) -> SensorNoise:
        """The named level (``LEVELS``); ValueError naming the levels otherwise."""
        if level not in LEVELS:
            raise ValueError(f"unknown sensor-noise level {level!r}; levels: {list(LEVELS)}")
        return LEVELS[level]

    @property
    def active(self) -> bool:
        """Whether anything is perturbed (``none``: nothing, bit-identical to no noise)."""
        return bool(self.depth_scale or self.lateral_px or self.edge_dropout_p
                    or self.mask_bleed_px or self.perturbs_state)

    @property
    def perturbs_view(self) -> bool:
        """Whether items 1-3 change a depth view."""
        return bool(self.depth_scale or self.lateral_px or self.edge_dropout_p
                    or self.mask_bleed_px)

    @property
    def perturbs_state(self) -> bool:
        """Whether items 4-5 change the hand pose or q."""
        return bool(self.pose_trans_m or self.pose_rot_deg or self.joint_deg)

    def to_dict(self) -> dict:
        return asdict(self)

    def sigma_z_m(self, z_m) -> np.ndarray:
        """Axial standard deviation (m) at camera-frame depth ``z_m`` (item 1)."""
        z = np.asarray(z_m, dtype=float)
        return self.depth_scale * (self.depth_a_m + self.depth_b_per_m
                                   * (z - self.depth_z0_m) ** 2)

    # --- the per-grasp generators ---------------------------------------------------------
    @staticmethod
    def generators(seed) -> dict[str, np.random.Generator]:
        """One generator per component (``COMPONENTS``) from the grasp's ``seed`` (a sequence
        of ints, e.g. (evaluation seed, grasp index)): ``default_rng([*seed, NOISE_STREAM,
        k])``. The network sources of one grasp draw the same pose and joint errors."""
        s = [int(v) for v in np.atleast_1d(seed)]
        return {name: np.random.default_rng([*s, NOISE_STREAM, k])
                for name, k in COMPONENTS.items()}

    # --- items 4-5: the state -------------------------------------------------------------
    def joint_angles(self, q_rad, rng: np.random.Generator) -> np.ndarray:
        """q' = q + N(0, sigma_q^2) per joint (rad; item 5); q itself when sigma_q = 0."""
        q = np.asarray(q_rad, dtype=float)
        if not self.joint_deg:
            return q
        return q + rng.normal(0.0, math.radians(self.joint_deg), size=q.shape)

    def pose_error(self, rng: np.random.Generator) -> np.ndarray:
        """dT (4x4) of item 4; the identity when sigma_t = sigma_r = 0."""
        from scipy.spatial.transform import Rotation

        dT = np.eye(4)
        if self.pose_rot_deg:
            dT[:3, :3] = Rotation.from_rotvec(
                rng.normal(0.0, math.radians(self.pose_rot_deg), size=3)).as_matrix()
        if self.pose_trans_m:
            dT[:3, 3] = rng.normal(0.0, self.pose_trans_m, size=3)
        return dT

    # --- items 1-3: the depth view --------------------------------------------------------
    def edge_pixels(self, view) -> np.ndarray:
        """(H, W) True for pixels with a return whose 8-neighbourhood (inside the image)
        holds a pixel with no return or a depth differing by more than ``edge_jump_m`` (item
        2; clean depths)."""
        z = depth_image(view)
        h, w = z.shape
        pad = np.pad(z, 1, constant_values=np.nan)  # outside the image: no neighbour
        hit = np.isfinite(z)
        edge = np.zeros((h, w), dtype=bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == dc == 0:
                    continue
                nb = pad[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
                with np.errstate(invalid="ignore"):
                    edge |= (nb == np.inf) | (np.abs(nb - z) > self.edge_jump_m)
        return edge & hit

    def apply_to_view(self, view, rng: np.random.Generator):
        """The noisy ``DepthView`` of a clean one (items 1-3, in this order: edge dropout on
        the clean depths, axial and lateral noise, mask bleed). The clean view itself when the
        level perturbs no view."""
        from scipy.ndimage import binary_dilation, binary_erosion

        from tmd_torque.perception.depth_view import DepthView

        if not self.perturbs_view:
            return view
        h, w = view.height, view.width
        rc = np.asarray(view.pixel_rc, dtype=np.int64)
        keep = np.ones(len(rc), dtype=bool)
        edge = self.edge_pixels(view)[rc[:, 0], rc[:, 1]] \
            if (self.edge_dropout_p or self.lateral_px) else np.zeros(len(rc), dtype=bool)
        if self.edge_dropout_p:
            keep &= ~(edge & (rng.random(len(rc)) < self.edge_dropout_p))
        R, cam = view.R_world_camera, view.camera_pos_world_m
        z = (view.points_world_m - cam) @ R[:, 2]
        if self.depth_scale:
            z = z + rng.normal(0.0, 1.0, size=z.shape) * self.sigma_z_m(z)
        u = rc[:, 1] + 0.5 - 0.5 * w
        v = rc[:, 0] + 0.5 - 0.5 * h
        if self.lateral_px:
            u = u + np.where(edge, rng.normal(0.0, self.lateral_px, size=u.shape), 0.0)
            v = v + np.where(edge, rng.normal(0.0, self.lateral_px, size=v.shape), 0.0)
        f = view.focal_px
        d_cam = np.stack([u / f, v / f, np.ones(len(u))], axis=1)
        pts = cam + z[:, None] * (d_cam @ R.T)
        keep &= z > 0
        obj = ~np.asarray(view.on_table, dtype=bool)
        if self.mask_bleed_px:
            k = int(rng.integers(-self.mask_bleed_px, self.mask_bleed_px + 1))
            if k:
                mask = np.zeros((h, w), dtype=bool)
                mask[rc[obj, 0], rc[obj, 1]] = True
                st = np.ones((3, 3), dtype=bool)
                mask = (binary_dilation(mask, st, iterations=k) if k > 0
                        else binary_erosion(mask, st, iterations=-k))
                obj = mask[rc[:, 0], rc[:, 1]]
        return DepthView(points_world_m=pts[keep], on_table=~obj[keep], pixel_rc=rc[keep],
                         camera_pos_world_m=cam, R_world_camera=R, width=w, height=h,
                         fov_deg=view.fov_deg)


def depth_image(view) -> np.ndarray:
    """(H, W) camera-frame depth z (m) of a ``DepthView``; inf where a pixel has no return."""
    z = np.full((view.height, view.width), np.inf)
    rc = np.asarray(view.pixel_rc, dtype=np.int64)
    z[rc[:, 0], rc[:, 1]] = (view.points_world_m - view.camera_pos_world_m) \
        @ view.R_world_camera[:, 2]
    return z


_NOMINAL = SensorNoise(level="nominal", depth_scale=1.0, lateral_px=0.8, edge_jump_m=0.02,
                       edge_dropout_p=0.5, mask_bleed_px=1, pose_trans_m=0.002,
                       pose_rot_deg=0.6, joint_deg=0.5)
#: the named levels (module docstring)
LEVELS: dict[str, SensorNoise] = {
    "none": SensorNoise(),
    "nominal": _NOMINAL,
    "high": replace(_NOMINAL, level="high", depth_scale=2.0, lateral_px=1.6, edge_dropout_p=0.8,
                    mask_bleed_px=2, pose_trans_m=0.004, pose_rot_deg=1.2, joint_deg=1.0),
}


def sensor_noise_level(level: str) -> SensorNoise:
    """``SensorNoise.from_level`` (for argument parsers: one-line ValueError)."""
    return SensorNoise.from_level(level)
