"""Synthetic single-view depth point clouds (for the completion of Sec. IV-A's observation o).

Camera: an ideal pinhole at ``camera_pos`` looking at ``look_at``, image ``width`` x ``height``
pixels, horizontal field of view ``fov_deg``, square pixels. Camera frame (ROS optical
convention): z along the optical axis, x to the right, y down; the image "up" is the world +z
projected into the image (world +y when looking straight down). Pixel (r, c) casts the ray

    d_cam(r, c) = ((c + 1/2 - W/2) / f, (r + 1/2 - H/2) / f, 1),   f = (W/2) / tan(fov/2),

and returns the first surface point x = camera_pos + t R_world_camera d_cam with the smallest
t > 0, if any: the mesh, else the table plane z = table_z_m (when given, within
``table_half_size_m`` of ``look_at``).

Ray casting is done by rasterisation, which is the same computation: with perspective projection
a triangle is hit by the ray of a pixel centre iff the pixel centre lies inside the projected
triangle, and the hit point is the exact ray-plane intersection t = (n . a) / (n . d) (n, a the
triangle's normal and a vertex, camera frame); a z-buffer keeps the smallest t per pixel. Cost is
O(pixels covered per triangle) instead of a ray-tree query per pixel (trimesh's own ray casting,
``mesh.ray.intersects_location``, is the independent check in the tests). Triangles with a vertex
closer than ``near_m`` to the camera plane are skipped (no clipping). ``rasterizer="compiled"``
(default) runs the per-triangle loop compiled (``kernels.rasterize_depth``), ``"numpy"`` the
same arithmetic vectorised over (triangle, pixel) pairs (the reference; the same depths).

Optional depth noise: t <- t + N(0, depth_noise_m^2) along the ray, drawn from the injected
generator ``rng`` (required when depth_noise_m > 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: how the triangles are rasterised: "compiled" (``kernels.rasterize_depth``, one loop over
#: each triangle's pixels) or "numpy" (the same arithmetic vectorised over (triangle, pixel)
#: pairs, the reference); both give the same depths to the bit (tested)
RASTERIZERS = ("compiled", "numpy")


@dataclass(frozen=True)
class DepthView:
    """A single-view point cloud in the world frame, with the camera that saw it.

    Attributes:
        points_world_m: (N, 3) observed points (m), world frame, one per pixel with a return.
        on_table: (N,) True where the point lies on the table plane, not on the mesh.
        pixel_rc: (N, 2) image row and column of each point.
        camera_pos_world_m: (3,) camera centre (m).
        R_world_camera: (3, 3) camera orientation (columns: camera x, y, z in the world).
        width, height: image size (pixels); fov_deg: horizontal field of view (deg).
    """

    points_world_m: np.ndarray
    on_table: np.ndarray
    pixel_rc: np.ndarray
    camera_pos_world_m: np.ndarray
    R_world_camera: np.ndarray  # noqa: N815
    width: int
    height: int
    fov_deg: float

    @property
    def object_points_world_m(self) -> np.ndarray:
        """Points on the mesh only (the table removed)."""
        return self.points_world_m[~self.on_table]

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(0.5 * math.radians(self.fov_deg))


def look_at_rotation(camera_pos, look_at) -> np.ndarray:
    """R_world_camera for a camera at camera_pos with its optical axis (z) toward look_at, x to
    the right and y down, the world +z up in the image (world +y if looking along -z/+z)."""
    c = np.asarray(camera_pos, dtype=float)
    t = np.asarray(look_at, dtype=float)
    z = t - c
    n = np.linalg.norm(z)
    if not n > 1e-9:
        raise ValueError("camera_pos and look_at must differ")
    z /= n
    up = np.array([0.0, 0.0, 1.0])
    if abs(z @ up) > 0.999:
        up = np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def render_point_cloud(mesh_world, camera_pos, look_at, width: int = 160, height: int = 120,
                       fov_deg: float = 45.0, *, table_z_m: float | None = None,
                       table_half_size_m: float = 0.5, depth_noise_m: float = 0.0,
                       rng: np.random.Generator | None = None, near_m: float = 0.01,
                       rasterizer: str = "compiled") -> DepthView:
    """Ray-cast ``mesh_world`` (trimesh or (F, 3, 3) triangles, world frame, m) from a pinhole
    camera; see the module docstring. Returns a ``DepthView``. ``rasterizer``: one of
    ``RASTERIZERS`` (the same depths; module docstring)."""
    if rasterizer not in RASTERIZERS:
        raise ValueError(f"rasterizer must be one of {RASTERIZERS}, got {rasterizer!r}")
    tris = np.asarray(mesh_world.triangles if hasattr(mesh_world, "triangles") else mesh_world,
                      dtype=float)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3) or not np.all(np.isfinite(tris)):
        raise ValueError("mesh_world must have finite triangles of shape (F, 3, 3)")
    cam = np.asarray(camera_pos, dtype=float)
    if cam.shape != (3,) or not np.all(np.isfinite(cam)):
        raise ValueError("camera_pos must be 3 finite numbers")
    width, height = int(width), int(height)
    if not (1 <= width <= 4096 and 1 <= height <= 4096):
        raise ValueError(f"image size must be 1..4096 pixels, got {width} x {height}")
    if not (0.0 < fov_deg < 179.0):
        raise ValueError(f"fov_deg must be in (0, 179), got {fov_deg}")
    if depth_noise_m < 0.0 or not math.isfinite(depth_noise_m):
        raise ValueError("depth_noise_m must be finite and >= 0")
    if depth_noise_m > 0.0 and rng is None:
        raise ValueError("depth noise needs an injected numpy.random.Generator (rng)")
    R = look_at_rotation(cam, look_at)
    f = 0.5 * width / math.tan(0.5 * math.radians(fov_deg))
    n_pix = width * height
    t_hit = np.full(n_pix, np.inf)

    v = (tris - cam) @ R  # camera frame, (F, 3, 3)
    if rasterizer == "compiled":
        from tmd_torque.perception.kernels import rasterize_depth

        t_hit = rasterize_depth(np.ascontiguousarray(v), width, height, float(f), float(near_m))
        v = v[:0]
    front = np.all(v[:, :, 2] > near_m, axis=1)
    v = v[front]
    if len(v):
        u_px = f * v[:, :, 0] / v[:, :, 2] + 0.5 * width - 0.5  # pixel-centre coordinates
        v_px = f * v[:, :, 1] / v[:, :, 2] + 0.5 * height - 0.5
        c0 = np.maximum(np.ceil(u_px.min(axis=1)), 0).astype(np.int64)
        c1 = np.minimum(np.floor(u_px.max(axis=1)), width - 1).astype(np.int64)
        r0 = np.maximum(np.ceil(v_px.min(axis=1)), 0).astype(np.int64)
        r1 = np.minimum(np.floor(v_px.max(axis=1)), height - 1).astype(np.int64)
        nc = np.maximum(c1 - c0 + 1, 0)
        nr = np.maximum(r1 - r0 + 1, 0)
        cnt = nc * nr
        keep = np.nonzero(cnt > 0)[0]
        if keep.size:
            k = cnt[keep]
            tri = np.repeat(keep, k)
            off = np.arange(tri.size) - np.repeat(np.cumsum(k) - k, k)
            cc = c0[tri] + off % nc[tri]
            rr = r0[tri] + off // nc[tri]
            au, av = u_px[tri, 0] - cc, v_px[tri, 0] - rr
            bu, bv = u_px[tri, 1] - cc, v_px[tri, 1] - rr
            cu, cv = u_px[tri, 2] - cc, v_px[tri, 2] - rr
            wa = bu * cv - bv * cu
            wb = cu * av - cv * au
            wc = au * bv - av * bu
            inside = ((wa >= 0) & (wb >= 0) & (wc >= 0)) | ((wa <= 0) & (wb <= 0) & (wc <= 0))
            inside &= (wa + wb + wc) != 0.0
            tri, cc, rr = tri[inside], cc[inside], rr[inside]
            d = np.stack([(cc + 0.5 - 0.5 * width) / f, (rr + 0.5 - 0.5 * height) / f,
                          np.ones(len(cc))], axis=1)
            a = v[tri, 0]
            nrm = np.cross(v[tri, 1] - a, v[tri, 2] - a)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.einsum("ij,ij->i", nrm, a) / np.einsum("ij,ij->i", nrm, d)
            ok = np.isfinite(t) & (t > 0)
            pix = rr[ok] * width + cc[ok]
            np.minimum.at(t_hit, pix, t[ok])

    rows, cols = np.divmod(np.arange(n_pix), width)
    d_cam = np.stack([(cols + 0.5 - 0.5 * width) / f, (rows + 0.5 - 0.5 * height) / f,
                      np.ones(n_pix)], axis=1)
    d_world = d_cam @ R.T
    on_table = np.zeros(n_pix, dtype=bool)
    if table_z_m is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t_tab = (float(table_z_m) - cam[2]) / d_world[:, 2]
        centre = np.asarray(look_at, dtype=float)
        in_ext = np.ones(n_pix, dtype=bool)
        for a in range(2):  # the table point's x and y within the half size of the centre
            in_ext &= np.abs(cam[a] + t_tab * d_world[:, a] - centre[a]) <= table_half_size_m
        tab = np.isfinite(t_tab) & (t_tab > 0) & in_ext & (t_tab < t_hit)
        t_hit = np.where(tab, t_tab, t_hit)
        on_table = tab
    hit = np.isfinite(t_hit)
    t_final = t_hit[hit]
    if depth_noise_m > 0.0:
        t_final = t_final + rng.normal(0.0, depth_noise_m, size=t_final.shape)
    points = cam + t_final[:, None] * d_world[hit]
    return DepthView(points_world_m=points, on_table=on_table[hit],
                     pixel_rc=np.stack([rows[hit], cols[hit]], axis=1),
                     camera_pos_world_m=cam.copy(), R_world_camera=R, width=width, height=height,
                     fov_deg=float(fov_deg))
