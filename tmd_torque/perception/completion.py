"""Geometric shape completion of a single-view depth point cloud (observation o of Sec. IV-A).

The network of Sec. IV-A sees the object as an SDF; a depth camera sees only the front of it. The
authors complete the unseen side with a learned completion (0.7 s per view, facts file); this is a
geometric one in the spirit of Bohg et al. 2011 ("Mind the gap: robotic grasping under incomplete
observation"): household objects standing on a table are mostly mirror symmetric about a
vertical plane, and the visible points, mirrored about the right plane, cover the back side.

Steps (all in the world frame W, table plane z = table_z_m, camera centre c):

1. Object points x_i (above the table by more than ``table_tol_m``) and the other observed points
   (the table, the background), which mark space the camera saw to be free.
2. Candidate planes: vertical (normal n(theta) = (cos theta, sin theta, 0), so the mirrored object
   still stands on the table), theta within +-``max_angle_deg`` of the horizontal viewing
   direction (the plane faces the camera: mirroring about it moves the front surface to the
   back; a plane that contains the viewing direction would only swap left and right and add
   nothing unseen), offset n . x = n . xbar + s for s in [0, ``max_offset_frac`` * extent] behind
   the centroid xbar of the visible points (extent = their largest horizontal spread).
   Mirror: x' = x - 2 (n . x - n . xbar - s) n.
3. Score (visibility constraint of Bohg et al.): a mirrored point x' seen from c along
   u = (x' - c)/|x' - c| at range r' = |x' - c| violates the observation when the camera saw a
   surface farther away in that direction (an observed point within ``ray_radius`` of u with
   range r_obs > r' + ``depth_tol_m``, or no return at all in a direction inside the observed
   field of view, i.e. the cone of the observed rays): the camera would have seen x'. Mirrored
   points behind the observed surface (occluded) or on it are consistent; mirrored points below
   the table violate as well. The angular ray radius is 1.5 x the median angular spacing of the
   observed points (about 1.5 pixels). cost(theta, s) = violating fraction + ``compact_weight``
   * s / extent: among consistent planes the most compact completion wins (an elevated camera sees
   the table behind the object, which bounds s from above; the silhouette bounds it from below).
   If even the best plane has a violating fraction above ``max_violation``, the object is not
   mirror symmetric in a way this view supports, and the mirrored points are not used.
4. Plausibility (a view-consistent plane can still be absurd: mirrored points that land outside
   the camera's field of view contradict nothing, so for a long object the best plane could lie
   far behind it, e.g. 048_hammer: 0.26 m behind the visible points, a completed shape 0.82 m
   across; bench/bench_voxelizer.py --split test). A plane is plausible if it lies at most
   ``max_plane_gap_frac`` * extent behind the deepest visible point (along n; a face-on box
   shows no depth, its plane lies half its unseen depth behind, allowed up to half the visible
   extent) and the completed shape (with its footprint) has a diameter (largest extent)
   <= max(``max_extent_m``, diameter of the visible hull) (a size prior: no larger than an
   object the hand can hold; the 48^3 grid of 5 mm is 0.24 m wide) and <= ``max_growth`` *
   the visible hull's diameter. The plausible plane of lowest cost is used if its violating
   fraction is <= ``max_violation`` (as in step 3). Else the completion falls back to the
   visible hull and says why in ``CompletionResult.fallback_reason`` (a string that starts
   with one of ``FALLBACK_REASONS``; also for step 3's fallback), for the callers to log.
5. Support: the object stands on the table if its lowest visible point is within
   ``support_gap_m`` of it; then the completed points' projections onto z = table_z_m are added
   (the unseen bottom is the footprint).
6. Surface: the convex hull of visible + mirrored (+ footprint) points, a closed, watertight mesh
   whose SDF ``sdf_grid.sdf_from_mesh`` computes exactly. Convex hull rather than an alpha shape
   or Poisson surface: it is parameter-free and never has holes (the sign of the SDF stays
   correct), it is what the simulator collides with anyway (tmd_torque.objects: MuJoCo collides
   every mesh object as its convex hull), and a single view rarely shows concavities reliably;
   cavities (mug, bowl) are filled in (measured in bench/bench_voxelizer.py).

``method="visible_hull"`` skips steps 2-4 (hull of the visible points and their footprint): the
baseline that the completion must beat.

Scoring (``CompletionConfig.scorer``): ``"buckets"`` counts the violations of all candidate
planes in one compiled loop (``tmd_torque.perception.kernels.ray_violation_counts``), the
observed directions in a 2-D bucket grid whose cells are one ray radius wide, which finds the
same nearest observed ray as the KD tree; ``"kdtree"`` is the reference, one KD-tree query
(``scipy.spatial.cKDTree``) per candidate plane; ``"lazy"`` (default) gives the same completion
counting only what steps 3-4 read: the choice walks the planes in order of cost, stopping at
the first plausible plane that contradicts the view or passes the size check, so it needs the
exact costs of a sorted prefix only. The planes come out best first over lower bounds
(``kernels.best_first_next``): a partly counted plane's cost is at least (violations so far) /
n + compact weight term; the plane of least bound is counted on until it is exact (given out:
no other plane can sort before it) or its bound passes the next one's (ties by the search
order, as the stable sort of the full costs). Where the best plane contradicts much of the view
(the bound of every plane must pass a high cost), the planes left are counted to their end
after ``LAZY_BUDGET`` of all tests. The hull of step 6 is oriented by qhull's
outward facet normals (``_hull_mesh``), the same faces that trimesh's ``fix_normals`` makes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree
from scipy.spatial.distance import pdist

METHODS = ("mirror_hull", "visible_hull")
#: how step 3 scores the candidate planes (module docstring, "Scoring")
SCORERS = ("lazy", "buckets", "kdtree")
#: Prefixes of ``CompletionResult.fallback_reason`` (module docstring, step 4):
#: no candidate plane agrees with the view; the only planes that agree lie too far behind the
#: visible points; the completed shape would exceed the size prior; or grow the visible hull by
#: more than ``max_growth``.
FALLBACK_REASONS = ("mirror_inconsistent", "plane_too_far", "too_large", "grows_too_much")


@dataclass(frozen=True)
class CompletionConfig:
    """Parameters of ``complete_shape`` (module docstring, steps 1-5)."""

    method: str = "mirror_hull"
    table_tol_m: float = 0.003
    support_gap_m: float = 0.01
    max_angle_deg: float = 45.0
    angle_step_deg: float = 7.5
    max_offset_frac: float = 1.0
    offset_step_m: float = 0.003
    depth_tol_m: float = 0.004
    compact_weight: float = 0.05
    max_violation: float = 0.01
    max_score_points: int = 300
    min_points: int = 10
    max_plane_gap_frac: float = 0.5  # step 4: plane at most this x extent behind the points
    max_extent_m: float = 0.30  # step 4: size prior on the completed diameter (m)
    max_growth: float = 1.5  # step 4: completed diameter <= this x the visible hull's
    scorer: str = "lazy"  # step 3: "lazy", "buckets" (compiled) or "kdtree" (the reference)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.scorer not in SCORERS:
            raise ValueError(f"scorer must be one of {SCORERS}, got {self.scorer!r}")
        for name in ("table_tol_m", "support_gap_m", "max_angle_deg", "max_offset_frac",
                     "depth_tol_m", "compact_weight", "max_violation", "max_plane_gap_frac"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"CompletionConfig.{name} must be finite and >= 0, got {v}")
        for name in ("angle_step_deg", "offset_step_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"CompletionConfig.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.max_extent_m) and self.max_extent_m > 0.0):
            raise ValueError(f"CompletionConfig.max_extent_m must be finite and > 0, "
                             f"got {self.max_extent_m}")
        if not (math.isfinite(self.max_growth) and self.max_growth >= 1.0):
            raise ValueError(f"CompletionConfig.max_growth must be finite and >= 1, "
                             f"got {self.max_growth}")
        if self.max_score_points < 10 or self.min_points < 4:
            raise ValueError("max_score_points must be >= 10 and min_points >= 4")


@dataclass(frozen=True)
class CompletionResult:
    """A completed shape in the world frame.

    Attributes:
        mesh_world: closed convex surface (trimesh, m, world frame).
        points_world_m: (M, 3) the points it is the hull of (visible, mirrored, footprint).
        visible_world_m: (N, 3) the object points used (table points removed).
        plane_normal: (3,) normal of the chosen symmetry plane (None for visible_hull).
        plane_offset_m: n . x of the plane (m) (None for visible_hull).
        violation: fraction of mirrored points that contradict the view (0 for visible_hull).
        on_table: whether the support constraint (footprint) was applied.
        fallback_reason: None when the mirrored points are used (or method is visible_hull);
            else why ``mirror_hull`` fell back to the visible hull, starting with one of
            ``FALLBACK_REASONS`` (module docstring, step 4). Callers log it.
        extent_m: diameter (largest extent, m) of the completed points (with the footprint).
        visible_extent_m: diameter (m) of the visible hull's points (visible + footprint).
    """

    mesh_world: trimesh.Trimesh
    points_world_m: np.ndarray
    visible_world_m: np.ndarray
    plane_normal: np.ndarray | None
    plane_offset_m: float | None
    violation: float
    on_table: bool
    fallback_reason: str | None = None
    extent_m: float = float("nan")
    visible_extent_m: float = float("nan")


def _check_cloud(points, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what} must have shape (N, 3), got {np.shape(points)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} contain NaN or inf")
    return p


def _col_min_max(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column minimum and maximum of an (N, d) array (``a.min(axis=0)``, ``a.max(axis=0)``
    exactly, by 1-D reductions of its columns: many times faster for a few columns)."""
    return (np.array([a[:, i].min() for i in range(a.shape[1])]),
            np.array([a[:, i].max() for i in range(a.shape[1])]))


def _bucket_grid(q: np.ndarray, cell_m: float, compiled: bool = False):
    """Uniform 2-D buckets of edge ``cell_m`` over the points q (N, 2): (q_lo, gx, gy, CSR
    offsets of the gx x gy cells, the points' order sorted by cell). One empty ring of cells
    around the points; the cells are widened if there would be more than 2048 per side.
    ``compiled``: the same buckets by one counting sort (``kernels.bucket_sort``)."""
    q_min, q_max = _col_min_max(q)
    cell_m = max(cell_m, float(np.max(q_max - q_min)) / 2048.0)
    q_lo = q_min - 1e-9 - cell_m
    if compiled:
        from tmd_torque.perception.kernels import bucket_sort

        # the largest cell index per axis is the one of the largest coordinate (floor is
        # monotonic): the kernels' own cell formula
        gx, gy = (int(math.floor((q_max[a] - q_lo[a]) / cell_m)) + 2 for a in range(2))
        start, order = bucket_sort(np.ascontiguousarray(q), q_lo, cell_m, gx, gy)
        return q_lo, cell_m, gx, gy, start, order
    g = np.floor((q - q_lo) / cell_m).astype(np.int64)  # the kernels' own cell formula
    gx, gy = int(g[:, 0].max()) + 2, int(g[:, 1].max()) + 2
    cid = g[:, 0] * gy + g[:, 1]
    order = np.argsort(cid, kind="stable")
    start = np.zeros(gx * gy + 1, dtype=np.int64)
    np.cumsum(np.bincount(cid, minlength=gx * gy), out=start[1:])
    return q_lo, cell_m, gx, gy, start, order


class _View:
    """Observed rays from the camera: unit directions (bucketed; a KD tree for the reference
    scorer) and ranges."""

    def __init__(self, camera: np.ndarray, observed: np.ndarray, compiled: bool = False) -> None:
        self.compiled = compiled  # buckets by kernels.bucket_sort (the same buckets)
        self._nn_cell_factor = 1.0 if compiled else 2.0
        rel = observed - camera
        self.r = np.linalg.norm(rel, axis=1)
        if np.any(self.r <= 1e-6):
            raise ValueError("an observed point coincides with the camera position")
        self.u = rel / self.r[:, None]
        self._tree = None
        self._buckets = None
        self.camera = camera
        mean = self.u.mean(axis=0)
        self.axis = mean / np.linalg.norm(mean)
        a = self.axis
        e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(a, self.e1)
        self.q = np.stack([self.u @ self.e1, self.u @ self.e2], axis=1)
        if len(observed) > 1:
            spacing = float(np.median(self._nn_distances()))
        else:
            spacing = 1e-3
        self.ray_radius = 1.5 * max(spacing, 1e-5)
        self.cos_field = float(np.min(self.u @ self.axis))

    @property
    def tree(self) -> cKDTree:
        """KD tree of the observed directions (built at first use: the reference scorer)."""
        if self._tree is None:
            self._tree = cKDTree(self.u)
        return self._tree

    def _nn_distances(self) -> np.ndarray:
        """Each observed direction's distance to its nearest other one: the KD tree's
        ``query(u, k=2)[0][:, 1]``, from buckets of growing size (exact where the nearest lies
        within one cell; ``kernels.bucket_nn_distances``), the KD tree for what remains."""
        from tmd_torque.perception.kernels import bucket_nn_distances

        n = len(self.u)
        q_min, q_max = _col_min_max(self.q)
        extent = float(np.max(q_max - q_min))
        # ~2 mean spacings of a uniform cloud (compiled: ~1, fewer rays per 3 x 3 cells; a ray
        # whose nearest lies farther is retried with cells 4x as wide)
        cell = self._nn_cell_factor * max(extent, 1e-9) / math.sqrt(n)
        out = np.full(n, -1.0)
        todo = np.arange(n)
        for _ in range(4):
            q_lo, cell_m, gx, gy, start, order = _bucket_grid(self.q, cell, self.compiled)
            rank = np.empty(n, dtype=np.int64)
            rank[order] = np.arange(n)
            d = bucket_nn_distances(np.ascontiguousarray(self.u[order]),
                                    np.ascontiguousarray(self.q[order]), q_lo, cell_m, gx, gy,
                                    start, rank[todo])
            ok = d >= 0.0
            out[todo[ok]] = d[ok]
            todo = todo[~ok]
            if todo.size == 0:
                return out
            cell *= 4.0
        out[todo] = self.tree.query(self.u[todo], k=2)[0][:, 1]
        return out

    def violations(self, pts: np.ndarray, depth_tol_m: float) -> np.ndarray:
        """True for points the camera would have seen in front of an observed surface."""
        rel = pts - self.camera
        r = np.linalg.norm(rel, axis=1)
        u = rel / np.maximum(r, 1e-9)[:, None]
        d, idx = self.tree.query(u, k=1, distance_upper_bound=self.ray_radius)
        seen = np.isfinite(d)
        # a direction inside the observed field of view without any return is free space
        bad = (u @ self.axis) >= self.cos_field
        bad[seen] = self.r[idx[seen]] > r[seen] + depth_tol_m
        return bad

    def violation_counts(self, score_pts: np.ndarray, h: np.ndarray, normals: np.ndarray,
                         offsets: np.ndarray, depth_tol_m: float, z_min_m: float) -> np.ndarray:
        """(n_theta, n_offsets) counts of the mirrored score points that ``violations`` flags or
        that lie below z_min_m, for all candidate planes at once (module docstring, Scoring)."""
        from tmd_torque.perception.kernels import ray_violation_counts

        # cells at least one ray radius wide (projection onto the plane does not increase
        # distances: every observed ray within the radius is in the 3 x 3 cells around u's)
        q_lo, cell, gx, gy, start, order = self._ray_buckets()
        return ray_violation_counts(
            np.ascontiguousarray(score_pts, dtype=float), np.ascontiguousarray(h, dtype=float),
            np.ascontiguousarray(normals, dtype=float), np.ascontiguousarray(offsets, dtype=float),
            np.asarray(self.camera, dtype=float), np.asarray(self.axis, dtype=float),
            self.cos_field, self.e1, self.e2, q_lo, cell, gx, gy, start,
            np.ascontiguousarray(self.u[order]), np.ascontiguousarray(self.r[order]),
            self.ray_radius, float(depth_tol_m), float(z_min_m))

    def _ray_buckets(self):
        """The observed directions' buckets one ray radius wide (built once)."""
        if self._buckets is None:
            self._buckets = _bucket_grid(self.q, self.ray_radius, self.compiled)
        return self._buckets


#: share of all (plane, score point) tests after which the lazy scorer counts every plane left
#: to its end (``kernels.best_first_next``): a view whose best plane contradicts much of it
#: needs most tests anyway, and plane by plane they are cheaper (the same counts either way)
LAZY_BUDGET = 0.4


def _lazy_counts(view: _View, score_pts, h, normals, offsets, gap_k, compact_k, gap_max,
                 size_check, size_ok, z_min_m: float, config: CompletionConfig) -> np.ndarray:
    """Violation counts (flat, k = i n_offsets + j) of the candidate planes, exact for the
    planes that the plane choice of ``complete_shape`` (steps 3-4) reads and lower bounds for
    the others (module docstring, "Scoring").

    The planes come out in the order of their exact costs (``kernels.best_first_next``: best
    first over the lower bounds counts / n + compact of partly counted planes), and the walk
    of step 4 runs on them as they come: it stops at the first plausible plane (gap <=
    gap_max) that contradicts the view (a fallback) or whose completed shape passes the size
    check ``size_ok(size_check(k)[0])``. Every plane not given out by then has a bound that
    sorts after the last one given out, so the sorted costs (ties by k) start with the same
    planes in the same order as the exact ones, and the choice is the same."""
    from tmd_torque.perception.kernels import best_first_init, best_first_next

    n_s, n_k = len(score_pts), len(gap_k)
    mv = config.max_violation
    pts = np.ascontiguousarray(score_pts, dtype=float)
    hh = np.ascontiguousarray(h, dtype=float)
    nrm = np.ascontiguousarray(normals, dtype=float)
    offs = np.ascontiguousarray(offsets, dtype=float)
    compact = np.ascontiguousarray(compact_k, dtype=float)
    q_lo, cell, gx, gy, start, order = view._ray_buckets()
    u_s, r_s = np.ascontiguousarray(view.u[order]), np.ascontiguousarray(view.r[order])
    hkey, hidx = np.empty(n_k), np.empty(n_k, dtype=np.int64)
    # budget: beyond LAZY_BUDGET x all the point tests, the rest is counted plane by plane
    state = np.array([best_first_init(compact, hkey, hidx),
                      int(LAZY_BUDGET * n_k * n_s), 0], dtype=np.int64)
    counts = np.zeros(n_k, dtype=np.int64)
    done = np.zeros(n_k, dtype=np.int64)
    pops = np.zeros(n_k, dtype=np.int64)
    cam, axis = np.asarray(view.camera, dtype=float), np.asarray(view.axis, dtype=float)
    while True:
        k = best_first_next(state, hkey, hidx, counts, done, pops, compact, len(offsets), pts, hh,
                            nrm, offs, cam, axis, view.cos_field, view.e1, view.e2, q_lo, cell,
                            gx, gy, start, u_s, r_s, view.ray_radius, float(config.depth_tol_m),
                            float(z_min_m))
        if k < 0:
            return counts
        if gap_k[k] <= gap_max:
            if counts[k] / n_s > mv or size_ok(size_check(k)[0]):
                return counts


def _hull_or_none(points: np.ndarray):
    """scipy's ConvexHull of the points, None where qhull fails (flat or degenerate)."""
    try:
        return ConvexHull(points)
    except (QhullError, ValueError):
        return None


def _hull_mesh(points: np.ndarray, hull=None) -> trimesh.Trimesh:
    """The convex hull of the points as an outward-wound trimesh (``hull``: their ConvexHull,
    if already computed)."""
    if hull is None:
        try:
            hull = ConvexHull(points)
        except (QhullError, ValueError) as exc:
            raise ValueError(f"the completed points span no volume (convex hull failed: "
                             f"{exc})") from exc
    # outward winding from qhull's facet normals, flipped as trimesh.repair.fix_normals flips
    # (np.fliplr): the faces that fix_normals makes, without its face-adjacency traversal
    faces = hull.simplices.copy()
    tri = points[faces]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", nrm, hull.equations[:, :3]) < 0.0
    faces[flip] = np.fliplr(faces[flip])
    mesh = trimesh.Trimesh(vertices=points, faces=faces, process=True)
    mesh.remove_unreferenced_vertices()
    return mesh


def _diameter(points: np.ndarray, hull=None) -> float:
    """Largest distance between two of the points (over their convex hull's vertices; ``hull``:
    their ConvexHull, if already computed)."""
    if len(points) < 2:
        return 0.0
    hull = hull if hull is not None else _hull_or_none(points)
    if hull is not None:
        points = points[hull.vertices]
    else:  # flat or degenerate: all points (subsampled)
        points = points[:: max(1, len(points) // 2000)]
    return float(np.max(pdist(points)))


def _with_footprint(points: np.ndarray, table_z_m: float, on_table: bool) -> np.ndarray:
    if not on_table:
        return points
    foot = points.copy()
    foot[:, 2] = table_z_m
    return np.concatenate([points, foot])


def complete_shape(points_world_m, camera_pos_world_m, *, table_z_m: float = 0.0,
                   free_points_world_m=None,
                   config: CompletionConfig = CompletionConfig(),
                   timings: dict | None = None) -> CompletionResult:
    """Complete a single-view object point cloud (module docstring).

    Args:
        points_world_m: (N, 3) observed points of the object (world frame, m); points within
            ``table_tol_m`` of the table or below it are dropped.
        camera_pos_world_m: (3,) camera centre (m).
        table_z_m: height of the table plane (m).
        free_points_world_m: optional (K, 3) other observed points (table, background) that
            mark free space for the visibility score.
        config: ``CompletionConfig``.
        timings: optional dict that receives the CPU time (s, ``time.process_time``) of the
            stages "visible_hull" (steps 1 and 6 of the visible points), "rays" (the observed
            directions, their buckets and ray radius), "planes" (steps 2-4: scoring, choice,
            size checks) and "mesh" (the completed hull as a mesh), for profiling.
    """
    clock = [time.process_time()]

    def lap(stage: str) -> None:
        if timings is not None:
            now = time.process_time()
            timings[stage] = timings.get(stage, 0.0) + now - clock[0]
            clock[0] = now

    pts = _check_cloud(points_world_m, "points_world_m")
    cam = np.asarray(camera_pos_world_m, dtype=float)
    if cam.shape != (3,) or not np.all(np.isfinite(cam)):
        raise ValueError("camera_pos_world_m must be 3 finite numbers")
    if not math.isfinite(table_z_m):
        raise ValueError("table_z_m must be finite")
    free = np.zeros((0, 3)) if free_points_world_m is None else _check_cloud(
        free_points_world_m, "free_points_world_m")
    above = pts[:, 2] > table_z_m + config.table_tol_m
    obj = pts[above]
    free = np.concatenate([free, pts[~above]])
    if len(obj) < config.min_points:
        raise ValueError(f"only {len(obj)} object points above the table "
                         f"(need {config.min_points})")
    on_table = bool(obj[:, 2].min() - table_z_m <= config.support_gap_m)

    plane_n, plane_o, violation, reason = None, None, 0.0, None
    completed = obj
    # the hull of the points that will be completed, computed once (extent, mesh)
    completed_fp = _with_footprint(obj, table_z_m, on_table)
    completed_hull = _hull_or_none(completed_fp) if len(completed_fp) >= 2 else None
    visible_extent = _diameter(completed_fp, completed_hull)
    lap("visible_hull")
    if config.method == "mirror_hull":
        view = _View(cam, np.concatenate([obj, free]), compiled=config.scorer == "lazy")
        if config.scorer != "kdtree":
            view._ray_buckets()
        lap("rays")
        xbar = obj.mean(axis=0)
        horiz = xbar[:2] - cam[:2]
        theta0 = math.atan2(horiz[1], horiz[0]) if np.linalg.norm(horiz) > 1e-9 else 0.0
        spread = obj[:, :2] - xbar[:2]
        extent = float(2.0 * np.max(np.linalg.norm(spread, axis=1)))
        step = max(1, len(obj) // config.max_score_points)
        score_pts = obj[::step]
        n_ang = int(round(config.max_angle_deg / config.angle_step_deg))
        thetas = theta0 + np.radians(config.angle_step_deg) * np.arange(-n_ang, n_ang + 1)
        offsets = np.arange(0.0, config.max_offset_frac * extent + 1e-12, config.offset_step_m)
        gap_max = config.max_plane_gap_frac * extent
        size_max = max(config.max_extent_m, visible_extent)
        grow_max = config.max_growth * visible_extent
        normals = np.array([[math.cos(th), math.sin(th), 0.0] for th in thetas])
        h_all = [(score_pts - xbar) @ normals[i] for i in range(len(thetas))]
        z_min = table_z_m - config.depth_tol_m
        n_s, n_o = len(score_pts), len(offsets)
        h_deep = np.empty(len(thetas))
        for i, th in enumerate(thetas):
            n = np.array([math.cos(th), math.sin(th), 0.0])
            h_deep[i] = float(np.max((obj - xbar) @ n))
        # candidate k = i n_o + j (the search order): theta_i, s_j
        s_k = np.tile(offsets, len(thetas))
        gap_k = s_k - np.repeat(h_deep, n_o)  # behind the deepest visible point
        compact_k = config.compact_weight * s_k / max(extent, 1e-9)
        sizes = {}

        def size_check(k):
            """(extent of the completed shape, cloud, cloud with footprint, its hull) of
            candidate k (memoized: the lazy scorer's scan and the choice below share it)."""
            if k not in sizes:
                n = np.array([math.cos(thetas[k // n_o]), math.sin(thetas[k // n_o]), 0.0])
                mirrored = obj - 2.0 * ((obj - xbar) @ n - s_k[k])[:, None] * n
                cloud = np.concatenate([obj, mirrored])
                c_min, c_max = _col_min_max(cloud)
                ext_c = float(np.max(c_max - c_min))  # <= the diameter: a cheap reject
                cloud_fp = hull_c = None
                if ext_c <= min(size_max, grow_max) + 1e-9:
                    cloud_fp = _with_footprint(cloud, table_z_m, on_table)
                    hull_c = _hull_or_none(cloud_fp)
                    ext_c = _diameter(cloud_fp, hull_c)
                sizes[k] = (ext_c, cloud, cloud_fp, hull_c)
            return sizes[k]

        if config.scorer == "lazy":
            counts = _lazy_counts(view, score_pts, np.stack(h_all), normals, offsets, gap_k,
                                  compact_k, gap_max, size_check,
                                  lambda e: e <= size_max + 1e-9 and e <= grow_max + 1e-9,
                                  z_min, config)
        elif config.scorer == "buckets":
            counts = view.violation_counts(score_pts, np.stack(h_all), normals, offsets,
                                           config.depth_tol_m, z_min).reshape(-1)
        else:
            counts = np.empty(len(s_k), dtype=np.int64)
            for i, th in enumerate(thetas):
                n = np.array([math.cos(th), math.sin(th), 0.0])
                h = h_all[i]  # signed height above the plane through xbar
                for j, s in enumerate(offsets):
                    mirrored = score_pts - 2.0 * (h - s)[:, None] * n
                    bad = view.violations(mirrored, config.depth_tol_m)
                    bad |= mirrored[:, 2] < z_min
                    counts[i * n_o + j] = int(np.sum(bad))
        frac_k = counts / n_s
        cost_k = frac_k + compact_k
        order = np.argsort(cost_k, kind="stable")  # equal costs keep the search order
        # (cost, frac, theta index, s, gap behind the deepest visible point, k); with the lazy
        # scorer, the planes after where the walk below ends hold bounds (it never reaches them)
        cands = list(zip(cost_k[order].tolist(), frac_k[order].tolist(),
                         (order // n_o).tolist(), s_k[order].tolist(), gap_k[order].tolist(),
                         order.tolist(), strict=True))
        violation = cands[0][1]
        size_reason = None
        for c in (c for c in cands if c[4] <= gap_max):  # the best plausible plane wins ...
            if c[1] > config.max_violation:  # ... if the view supports it (as without bounds)
                break
            n = np.array([math.cos(thetas[c[2]]), math.sin(thetas[c[2]]), 0.0])
            ext_c, cloud, cloud_fp, hull_c = size_check(c[5])
            if ext_c <= size_max + 1e-9 and ext_c <= grow_max + 1e-9:
                plane_n, plane_o, violation = n, float(xbar @ n + c[3]), c[1]
                completed = cloud
                completed_fp, completed_hull = cloud_fp, hull_c
                break
            if size_reason is None:  # the reason of the best view-consistent near plane
                violation = c[1]
                if ext_c > size_max + 1e-9:
                    size_reason = (f"too_large: mirrored about the best view-consistent plane "
                                   f"(gap {c[4]:+.3f} m behind the visible points), the shape "
                                   f"would be >= {ext_c:.3f} m across (size prior "
                                   f"{size_max:.3f} m: max_extent_m {config.max_extent_m:g} m "
                                   f"or the visible hull's {visible_extent:.3f} m)")
                else:
                    size_reason = (f"grows_too_much: mirrored about the best view-consistent "
                                   f"plane (gap {c[4]:+.3f} m behind the visible points), the "
                                   f"shape would be >= {ext_c:.3f} m across, "
                                   f"{ext_c / max(visible_extent, 1e-9):.2f} x the visible "
                                   f"hull's {visible_extent:.3f} m (limit "
                                   f"{config.max_growth:g} x)")
        if plane_n is None:
            best = cands[0]
            if size_reason is not None:
                reason = size_reason
            elif best[1] <= config.max_violation:  # it agrees with the view but lies too far
                violation = best[1]
                reason = (f"plane_too_far: the mirror plane that agrees best with the view lies "
                          f"{best[4]:.3f} m behind the deepest visible point (limit "
                          f"{gap_max:.3f} m = {config.max_plane_gap_frac:g} x visible extent "
                          f"{extent:.3f} m)")
            else:
                reason = (f"mirror_inconsistent: the best mirror plane contradicts the view for "
                          f"{violation:.1%} of the mirrored points (limit "
                          f"{config.max_violation:.1%})")
        if reason is not None:
            reason += "; visible hull used"
        lap("planes")
    completed = completed_fp  # = _with_footprint(completed, table_z_m, on_table)
    mesh = _hull_mesh(completed, completed_hull)
    extent_m = visible_extent if plane_n is None else _diameter(completed, completed_hull)
    lap("mesh")
    return CompletionResult(mesh_world=mesh, points_world_m=completed, visible_world_m=obj,
                            plane_normal=plane_n, plane_offset_m=plane_o,
                            violation=float(violation), on_table=on_table,
                            fallback_reason=reason, extent_m=extent_m,
                            visible_extent_m=visible_extent)
