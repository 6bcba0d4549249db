"""Labels of one object (Sec. IV-B): grasps x F_g with optimizer torques and simulated verdicts.

For object O (an ``ObjectEntry``), all randomness from generators seeded by
(seed, crc32(object_id)), so an object's labels do not depend on which dataset, worker or order
produced them:

1. Grasps: ``tmd_torque.grasps.sampler.sample_grasps`` (8 approach groups x best 3), from
   ``n_candidates`` candidates.
2. Per grasp j: the Sec. V-A protocol closes it in MuJoCo (``GraspSimulation.close``, object
   pose noise seed j; the sampler's holding check already ran exactly this closing, and it is
   taken from there rather than run again, ``label_object``'s ``reuse_closings``); the CLOSED
   grasp (measured q, actual hand pose relative to the object) is
   what the network sees and what is labelled: contacts = potential points within
   ``contact_threshold_m`` (0.25 mm by default, ``tmd_torque.grasps.contacts``; the sampler
   plans with the same threshold; ``problem_from_grasp``; or, with ``gap_window_m`` set, every
   potential point within the window with its gap, ``grasps.contacts``; with
   ``joint_stiffness_nm_per_rad`` set, the torques commanded through the joint impedance,
   tau_c = J^T f + K_p dq, Eq. 2a of ``optimizer.model``), F_g^max by
   ``tmd_torque.optimizer.fg_max`` (gravity along the object's -z).
3. Per grasp, K values F_g,jk ~ U(0.1 N, min(20 N, F_g^max)) (paper: one; K >= 4 here), each
   with the optimizer's minimal torques tau_jk (Eq. 6; status, objective, residuals, rigid-bound
   ratio; the unit-load optimum they are scaled from is a solve of its own, or, with
   ``unit_from_fg_max``, F_g^max's 1 N solve; every solve of the object with the solver's
   certificate, or with ``solver_certify_rtol``'s looser one) and its verdict in the
   simulation: tau_jk
   applied through Eq. (8) from the closed state, table removed, net weight F_g,jk for the
   protocol's hold time: held (no 6 mm drop), translation (mm), rotation (deg).
   Grasps with F_g^max < 0.1 N keep their record with zero labels; infeasible labels keep
   their status with NaN torques (never dropped; a training filter excludes them).
4. Optionally (``wrench_labels_per_grasp`` W > 0; off by default, and a configuration with
   W = 0 records and produces exactly what it did before the option existed), per labelled
   grasp W labels for a random external wrench on the object instead of a weight: in the hand
   frame, force F = f u, u uniform on the unit sphere, f ~ U(0, ``wrench_force_max_n`` = 10 N);
   torque about the centre of mass T = t v, v uniform on the sphere, t ~ U(0,
   ``wrench_torque_max_nm`` = 0.3 N m: a 10 N push 3 cm from the com). Each with the
   optimizer's minimal torques for w = [F; T] (Eq. 6, the same solver as the gravity labels)
   and the protocol's verdict under that wrench (``GraspSimulation.hold_wrench``: the object's
   weight cancelled, w applied to the object body at its com in the world frame, R_world_hand
   w; held = the com moved <= 6 mm in any direction). Stored as the ``wrench_*`` fields
   (``WRENCH_FIELDS``).

The result is a dict of numpy arrays (``LABEL_FIELDS``), written as one compressed npz shard by
``tmd_torque.data.generate``; strings are stored as fixed-width unicode (no pickles).
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from tmd_torque.bounds import GRASPABLE_EXTENT_M
from tmd_torque.data.split import ObjectEntry
from tmd_torque.grasps.contacts import DEFAULT_THRESHOLD_M
from tmd_torque.seeding import object_seed

#: the contact threshold of label configurations recorded before it was a field (ds_v1, ds_v2)
LEGACY_CONTACT_THRESHOLD_M = 1e-3

@dataclass(frozen=True)
class LabelConfig:
    """Settings of the labelling (module docstring). Forces in N."""

    seed: int = 0
    #: sampler candidates per object: 256 since the 0.25 mm threshold (fewer candidates have
    #: the thumb and a finger within it; 96 gave 4-14 grasps per object, 256 gave 6-24, each
    #: object labelled in 4-17 s: docs/GROUND_TRUTH.md section 7)
    n_candidates: int = 256
    labels_per_grasp: int = 4
    f_g_min_n: float = 0.1
    f_g_cap_n: float = 20.0
    fg_max_solves: int = 8
    #: relative precision of F_g^max (it only bounds the F_g interval; 3 % is ample)
    fg_max_rtol: float = 0.03
    #: wall-time budget of one grasp's labelling (s), None for none (the default: labels then
    #: depend on (seed, object) alone, not on the machine's speed; the solver's and F_g^max's
    #: iteration caps bound the work). Where it is set and reached, the remaining labels of the
    #: grasp are recorded as 'timeout', and F_g^max gets the same cap.
    grasp_budget_s: float | None = None
    #: contact threshold (m) of the sampler and of the labels (``tmd_torque.grasps.contacts``)
    contact_threshold_m: float = DEFAULT_THRESHOLD_M
    #: gap window (m) of the labels' contact model: None (default), the threshold's touching
    #: contacts; a window (e.g. ``grasps.contacts.DEFAULT_GAP_WINDOW_M``): every potential
    #: point within it with its gap, for F_g^max and the labels of the closed grasp (the
    #: sampler keeps its threshold). Recorded in manifests only when set.
    gap_window_m: float | None = None
    #: joint stiffness K_p (N m/rad) of the labels' torques: None (default), the paper's
    #: tau = J^T f; a value (the evaluation's ``SimSettings.k_p_nm_per_rad`` = 5): the
    #: commanded torques tau_c = J^T f + K_p dq of the impedance controller (Eq. 2a of
    #: ``optimizer.model``), for F_g^max and the labels. Recorded in manifests only when set.
    joint_stiffness_nm_per_rad: float | None = None
    #: the box (3b) of ``optimizer.model`` on the labels' displacements, (dq_max (rad),
    #: dv_max (m), dw_max (rad)), each > 0 or None (unbounded): None (default), free
    #: displacements (the paper's model). Used with ``gap_window_m`` (docs/GROUND_TRUTH.md
    #: section 17). Recorded in manifests only when set.
    displacement_bounds: tuple | None = None
    #: external-wrench labels per labelled grasp (module docstring, step 4); 0: none
    wrench_labels_per_grasp: int = 0
    #: largest |F| of a random external wrench (N)
    wrench_force_max_n: float = 10.0
    #: largest |T| about the com of a random external wrench (N m)
    wrench_torque_max_nm: float = 0.3
    #: step 3's unit-load optimum taken from F_g^max's own unlimited solve at 1 N
    #: (``FgMaxResult.unit_solution``) instead of a solve of its own: one solve per grasp less,
    #: other labels (another generator and without the solver's rescue: another local
    #: optimum can come out); False (default) keeps the labels as they were. Recorded in
    #: manifests only when set.
    unit_from_fg_max: bool = False
    #: the solver's certificate (``SolverOptions.certify_rtol``) for every solve of the object
    #: (the sampler's holding checks, F_g^max, the labels): None (default) keeps the solver's
    #: 1e-6; a looser one (e.g. 1e-3) ends a search whose best point is within that share of
    #: the rigid lower bound before CMA-ES: other labels (torques whose objective is within
    #: that share of the global optimum; F_g^max and so the drawn F_g move with the bracket's
    #: solves). Recorded in manifests only when set.
    solver_certify_rtol: float | None = None

    def __post_init__(self):
        if self.labels_per_grasp < 1 or self.n_candidates < 1 or self.fg_max_solves < 1:
            raise ValueError("labels_per_grasp, n_candidates and fg_max_solves must be >= 1")
        if not (isinstance(self.contact_threshold_m, (int, float))
                and 0 < self.contact_threshold_m <= 0.01):
            raise ValueError("contact_threshold_m must lie in (0, 0.01] m")
        if self.gap_window_m is not None and (
                isinstance(self.gap_window_m, bool)
                or not isinstance(self.gap_window_m, (int, float))
                or not 0 < self.gap_window_m <= 0.01):
            raise ValueError("gap_window_m must be None or lie in (0, 0.01] m")
        if not isinstance(self.unit_from_fg_max, bool):
            raise ValueError("unit_from_fg_max must be True or False")
        c = self.solver_certify_rtol
        if c is not None and (isinstance(c, bool) or not isinstance(c, (int, float))
                              or not 0 < c <= 0.1):
            raise ValueError(f"solver_certify_rtol must be None or lie in (0, 0.1], got {c!r}")
        kp = self.joint_stiffness_nm_per_rad
        if kp is not None and (isinstance(kp, bool) or not isinstance(kp, (int, float))
                               or not (math.isfinite(kp) and kp > 0)):
            raise ValueError(f"joint_stiffness_nm_per_rad must be None or a finite number > 0 "
                             f"(N m/rad), got {kp!r}")
        if self.displacement_bounds is not None:
            b = self.displacement_bounds
            if not isinstance(b, (tuple, list)) or len(b) != 3 or any(
                    isinstance(v, bool) or not (v is None or isinstance(v, (int, float)))
                    for v in b):
                raise ValueError(f"displacement_bounds must be None or (dq_max_rad, dv_max_m, "
                                 f"dw_max_rad), each a number or None, got {b!r}")
            object.__setattr__(self, "displacement_bounds", tuple(b))
            self.bounds()   # the values: finite and > 0, at least one set (ValueError)
        if not (0 < self.f_g_min_n < self.f_g_cap_n) or not (
                self.grasp_budget_s is None or self.grasp_budget_s > 0):
            raise ValueError("need 0 < f_g_min_n < f_g_cap_n and grasp_budget_s None or > 0")
        if self.wrench_labels_per_grasp < 0 or not (
                self.wrench_force_max_n > 0 and self.wrench_torque_max_nm >= 0):
            raise ValueError("need wrench_labels_per_grasp >= 0, wrench_force_max_n > 0 and "
                             "wrench_torque_max_nm >= 0")

    def bounds(self):
        """``displacement_bounds`` as an ``optimizer.model.DisplacementBounds`` (or None)."""
        if self.displacement_bounds is None:
            return None
        from tmd_torque.optimizer.model import DisplacementBounds

        b = DisplacementBounds(*self.displacement_bounds)
        if all(v is None for v in self.displacement_bounds):
            raise ValueError("displacement_bounds must bound dq, dv or dw (all are None)")
        return b

    def to_dict(self) -> dict:
        """The fields; without the wrench ones while wrench labels are off, so that such a
        configuration (and every shard and manifest it makes) is recorded as before they
        existed."""
        d = asdict(self)
        if self.gap_window_m is None:
            d.pop("gap_window_m")
        if not self.unit_from_fg_max:
            d.pop("unit_from_fg_max")
        if self.solver_certify_rtol is None:
            d.pop("solver_certify_rtol")
        if self.joint_stiffness_nm_per_rad is None:
            d.pop("joint_stiffness_nm_per_rad")
        if self.displacement_bounds is None:
            d.pop("displacement_bounds")
        else:
            d["displacement_bounds"] = list(self.displacement_bounds)
        if self.wrench_labels_per_grasp == 0:
            for k in _WRENCH_CONFIG:
                d.pop(k)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LabelConfig":
        """The configuration a manifest recorded; one without ``contact_threshold_m`` (made
        before it was a field) used ``LEGACY_CONTACT_THRESHOLD_M``."""
        d = dict(d)
        if d.get("displacement_bounds") is not None:
            d["displacement_bounds"] = tuple(d["displacement_bounds"])
        return cls(**{"contact_threshold_m": LEGACY_CONTACT_THRESHOLD_M, **d})


_WRENCH_CONFIG = ("wrench_labels_per_grasp", "wrench_force_max_n", "wrench_torque_max_nm")


def random_wrench(rng: np.random.Generator, force_max_n: float, torque_max_nm: float
                  ) -> np.ndarray:
    """[F; T] (6,): directions uniform on the sphere, magnitudes U(0, max) (module doc)."""
    u = rng.normal(size=3)
    v = rng.normal(size=3)
    f = force_max_n * rng.uniform()
    t = torque_max_nm * rng.uniform()
    return np.concatenate([f * u / np.linalg.norm(u), t * v / np.linalg.norm(v)])


def label_object(entry: ObjectEntry, cfg: LabelConfig,
                 solver_options=None, *, reuse_closings: bool = True,
                 reuse_solves: bool = True) -> tuple[dict, dict]:
    """(arrays, summary) of one object; raises ValueError for an object that cannot be used
    (unreadable mesh, too big for the hand), with the reason. ``solver_options``: the
    ``SolverOptions`` of every solve (None: the defaults; ``reference=True``: the numpy
    formulation, the same labels). ``reuse_closings``: step 2 takes the protocol closing of
    the sampler's holding check of grasp j (seed j, the same scene settings: the same closed
    state bit for bit, ``sim.protocol.close_and_bound``'s ``closed_by``) instead of closing
    the grasp again; False closes every grasp again (the same labels, one closing more per
    grasp). ``reuse_solves``: the object is labelled inside ``optimizer.solver.solve_memo``,
    so a solve that drew nothing from its generator (and the rigid F_g^max) is not repeated
    for the same problem and load: the label step's F_g^max starts with the holding check's
    1 N solve of the same closed grasp, and the unit-load optimum of step 3 is F_g^max's own
    1 N solve wherever that one was decided without CMA-ES (the same numbers; False solves
    each again)."""
    from tmd_torque.optimizer.solver import solve_memo

    with solve_memo() if reuse_solves else contextlib.nullcontext():
        return _label_object(entry, cfg, solver_options, reuse_closings)


def _label_object(entry: ObjectEntry, cfg: LabelConfig, solver_options,
                  reuse_closings: bool) -> tuple[dict, dict]:
    """The body of ``label_object``."""
    from tmd_torque.grasps.format import grasps_to_json
    from tmd_torque.grasps.sampler import SamplerConfig, sample_grasps
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object
    from tmd_torque.optimizer.fg_max import limit_utilisation
    from tmd_torque.optimizer.model import gravity_wrench
    from tmd_torque.optimizer.solver import solve
    from tmd_torque.sim.protocol import close_and_bound
    from tmd_torque.sim.scene import build_scene
    from tmd_torque.sim.settings import SimSettings

    if cfg.solver_certify_rtol is not None:
        from dataclasses import replace

        from tmd_torque.optimizer.solver import SolverOptions

        solver_options = replace(solver_options or SolverOptions(),
                                 certify_rtol=float(cfg.solver_certify_rtol))
    t0 = time.process_time()
    times = {"load_s": 0.0, "sampling_s": 0.0, "closing_s": 0.0, "fg_max_s": 0.0,
             "optimizer_s": 0.0, "sim_verdict_s": 0.0}
    obj = load_object(entry.spec)
    ext = float(np.max(obj.extents_m))
    if ext > GRASPABLE_EXTENT_M:
        raise ValueError(f"largest extent {ext:.3f} m > {GRASPABLE_EXTENT_M} m: too big for "
                         "the hand")
    times["load_s"] = time.process_time() - t0
    oseed = object_seed(entry.object_id)
    kin = HandKinematics()
    t = time.process_time()
    closings: dict | None = {} if reuse_closings else None
    grasps = sample_grasps(obj, np.random.default_rng([cfg.seed, oseed, 0]), cfg.n_candidates,
                           kin=kin, config=SamplerConfig(
                               contact_threshold_m=cfg.contact_threshold_m,
                               solver_options=solver_options), closings=closings)
    times["sampling_s"] = time.process_time() - t
    settings = SimSettings()
    # the label step's own scene, only where a grasp has no closing to reuse
    scene = build_scene(obj, settings) if grasps and (
        closings is None or any(j not in closings for j in range(len(grasps)))) else None
    K = cfg.labels_per_grasp
    g_rows: dict[str, list] = {k: [] for k in (
        "q_closed_rad", "p_hand_object_m", "quat_xyzw_object_hand", "f_g_max_n",
        "n_contacts", "n_sim_contacts", "closing_shift_mm", "grasp_group", "grasp_status")}
    l_rows: dict[str, list] = {k: [] for k in (
        "label_grasp", "f_g_n", "tau_nm", "status", "objective", "bound_ratio",
        "residual_force_n", "residual_torque_nm", "held", "translation_mm", "rotation_deg",
        "sim_verified", "source")}
    W = cfg.wrench_labels_per_grasp  # noqa: N806
    w_rows: dict[str, list] = {k: [] for k in WRENCH_FIELDS}
    if W:
        times["wrench_s"] = 0.0
    for j, grasp in enumerate(grasps):
        tg = time.perf_counter()
        status = "ok"
        try:
            b = close_and_bound(
                grasp, obj, seed=j, settings=settings, scene=scene, kin=kin,
                threshold_m=cfg.contact_threshold_m,
                fg_max_rng=np.random.default_rng([cfg.seed, oseed, 1, j]),
                f_g_rng=np.random.default_rng([cfg.seed, oseed, 2, j]), n_loads=K,
                f_g_min_n=cfg.f_g_min_n, f_g_cap_n=cfg.f_g_cap_n, fg_max_rtol=cfg.fg_max_rtol,
                fg_max_solves=cfg.fg_max_solves, fg_max_time_s=cfg.grasp_budget_s,
                solver_options=solver_options, gap_window_m=cfg.gap_window_m,
                joint_stiffness_nm_per_rad=cfg.joint_stiffness_nm_per_rad,
                displacement_bounds=cfg.bounds(),
                closed_by=None if closings is None else closings.pop(j, None))
            times["closing_s"] += b.closing_s
            times["fg_max_s"] += b.fg_max_s
            sim, closed, problem, g_dir, fm = b.sim, b.closed, b.problem, b.g_dir_hand, b.fg_max
            f_max = b.f_g_max_n
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            # a grasp the protocol or the optimizer cannot handle: recorded, never fatal
            g_rows["q_closed_rad"].append(np.full(12, np.nan))
            g_rows["p_hand_object_m"].append(np.full(3, np.nan))
            g_rows["quat_xyzw_object_hand"].append(np.full(4, np.nan))
            for k, v in (("f_g_max_n", np.nan), ("n_contacts", 0), ("n_sim_contacts", 0),
                         ("closing_shift_mm", np.nan), ("grasp_group", grasp.group)):
                g_rows[k].append(v)
            g_rows["grasp_status"].append(f"error: {type(exc).__name__}: {exc}"[:200])
            continue
        g_rows["q_closed_rad"].append(np.asarray(closed.q_closed_rad, float))
        g_rows["p_hand_object_m"].append(np.asarray(closed.p_object_hand_m, float))
        g_rows["quat_xyzw_object_hand"].append(np.asarray(closed.quat_xyzw_object_hand, float))
        g_rows["f_g_max_n"].append(f_max if math.isfinite(f_max) else cfg.f_g_cap_n)
        g_rows["n_contacts"].append(problem.n_contacts)
        g_rows["n_sim_contacts"].append(len(closed.contacts))
        g_rows["closing_shift_mm"].append(1e3 * closed.object_shift_closing_m)
        g_rows["grasp_group"].append(grasp.group)
        if not f_max >= cfg.f_g_min_n:
            g_rows["grasp_status"].append(
                f"f_g_max {f_max:.3g} N < {cfg.f_g_min_n} N ({fm.message or 'limits'})")
            continue
        g_rows["grasp_status"].append(status)
        # the unit-load optimum without limits: by homogeneity (module docstring) it gives the
        # exact optimum F tau_1 for every F whose scaled torques stay within the limits
        t = time.process_time()
        if cfg.unit_from_fg_max and fm.unit_solution is not None \
                and fm.unit_solution_load_n == 1.0:
            unit = fm.unit_solution
        else:
            unit = solve(problem.with_limits(), gravity_wrench(1.0, g_dir),
                         np.random.default_rng([cfg.seed, oseed, 4, j]), solver_options)
        times["optimizer_s"] += time.process_time() - t
        if unit.status == "optimal":
            rho_unit = limit_utilisation(unit.tau_nm, problem.tau_min_nm, problem.tau_max_nm)
        else:
            unit, rho_unit = None, math.inf
        for k, f_g in enumerate(b.f_g_n):
            l_rows["label_grasp"].append(len(g_rows["grasp_status"]) - 1)
            l_rows["f_g_n"].append(float(f_g))
            if cfg.grasp_budget_s is not None and time.perf_counter() - tg > cfg.grasp_budget_s:
                _append_missing(l_rows, "timeout")
                l_rows["source"].append("none")
                continue
            t = time.process_time()
            if unit is not None and f_g * rho_unit <= 1.0:
                sol = _scaled(unit, float(f_g))
            else:
                sol = solve(problem, gravity_wrench(float(f_g), g_dir),
                            np.random.default_rng([cfg.seed, oseed, 3, j, k]), solver_options)
            times["optimizer_s"] += time.process_time() - t
            l_rows["source"].append("scaled_unit" if sol is not None and unit is not None
                                    and f_g * rho_unit <= 1.0 else "solved")
            if sol.status != "optimal":
                _append_missing(l_rows, f"infeasible: {sol.reason}"[:120], sol)
                continue
            t = time.process_time()
            sim.apply_torques(sol.tau_nm)
            h = sim.hold(float(f_g))
            times["sim_verdict_s"] += time.process_time() - t
            conv = float(sol.convex_objective)
            l_rows["tau_nm"].append(np.asarray(sol.tau_nm, float))
            l_rows["status"].append("optimal")
            l_rows["objective"].append(float(sol.objective))
            l_rows["bound_ratio"].append(float(sol.objective / conv) if conv > 0 else np.nan)
            l_rows["residual_force_n"].append(float(sol.residual_force_n))
            l_rows["residual_torque_nm"].append(float(sol.residual_torque_nm))
            l_rows["held"].append(not h.broke)
            l_rows["translation_mm"].append(float(h.translation_mm))
            l_rows["rotation_deg"].append(float(h.rotation_deg))
            l_rows["sim_verified"].append(True)
        if W:
            t = time.process_time()
            _wrench_labels(w_rows, len(g_rows["grasp_status"]) - 1, W, cfg, problem, sim,
                           closed, np.random.default_rng([cfg.seed, oseed, 5, j]),
                           [cfg.seed, oseed, 6, j], solve, solver_options)
            times["wrench_s"] += time.process_time() - t
    arrays = _to_arrays(entry, cfg, grasps, g_rows, l_rows)
    if W:
        arrays.update(_wrench_arrays(w_rows))
    times["total_s"] = time.process_time() - t0
    summary = {"n_grasps": len(grasps), "n_labels": len(l_rows["f_g_n"]),
               "n_optimal": int(sum(s == "optimal" for s in l_rows["status"])),
               "n_held": int(sum(bool(v) for v in l_rows["held"])), "times": times}
    if W:
        summary["n_wrench_labels"] = len(w_rows["wrench_grasp"])
        summary["n_wrench_held"] = int(sum(w_rows["wrench_held"]))
    arrays["summary_json"] = np.array(json.dumps(summary))
    arrays["grasps_json"] = np.array(grasps_to_json(grasps) if grasps else "[]")
    return arrays, summary


def _wrench_labels(w_rows: dict, grasp_index: int, n: int, cfg: LabelConfig, problem, sim,
                   closed, rng: np.random.Generator, seed_prefix: list, solve,
                   solver_options=None) -> None:
    """``n`` external-wrench labels of one closed grasp (module docstring, step 4)."""
    from scipy.spatial.transform import Rotation

    R_wh = Rotation.from_quat(closed.quat_xyzw_world_hand).as_matrix()  # noqa: N806
    for k in range(n):
        w = random_wrench(rng, cfg.wrench_force_max_n, cfg.wrench_torque_max_nm)
        w_rows["wrench_grasp"].append(grasp_index)
        w_rows["wrench_hand"].append(w)
        sol = solve(problem, w, np.random.default_rng([*seed_prefix, k]), solver_options)
        if sol.status != "optimal":
            w_rows["wrench_tau_nm"].append(np.full(12, np.nan))
            w_rows["wrench_status"].append(f"infeasible: {sol.reason}"[:120])
            for key in ("wrench_objective", "wrench_translation_mm", "wrench_rotation_deg"):
                w_rows[key].append(np.nan)
            w_rows["wrench_held"].append(False)
            w_rows["wrench_sim_verified"].append(False)
            continue
        sim.apply_torques(sol.tau_nm)
        h = sim.hold_wrench(R_wh @ w[:3], R_wh @ w[3:])
        w_rows["wrench_tau_nm"].append(np.asarray(sol.tau_nm, float))
        w_rows["wrench_status"].append("optimal")
        w_rows["wrench_objective"].append(float(sol.objective))
        w_rows["wrench_held"].append(not h.broke)
        w_rows["wrench_translation_mm"].append(float(h.translation_mm))
        w_rows["wrench_rotation_deg"].append(float(h.rotation_deg))
        w_rows["wrench_sim_verified"].append(True)


def _wrench_arrays(w_rows: dict) -> dict:
    n = len(w_rows["wrench_grasp"])
    return {
        "wrench_grasp": np.asarray(w_rows["wrench_grasp"], dtype=np.int32),
        "wrench_hand": np.asarray(w_rows["wrench_hand"], dtype=np.float64).reshape(n, 6),
        "wrench_tau_nm": np.asarray(w_rows["wrench_tau_nm"], dtype=np.float64).reshape(n, 12),
        "wrench_status": (np.asarray(w_rows["wrench_status"], dtype="<U200") if n
                          else np.zeros(0, "<U1")),
        "wrench_objective": np.asarray(w_rows["wrench_objective"], dtype=np.float64),
        "wrench_held": np.asarray(w_rows["wrench_held"], dtype=bool),
        "wrench_translation_mm": np.asarray(w_rows["wrench_translation_mm"], dtype=np.float64),
        "wrench_rotation_deg": np.asarray(w_rows["wrench_rotation_deg"], dtype=np.float64),
        "wrench_sim_verified": np.asarray(w_rows["wrench_sim_verified"], dtype=bool),
    }


def _scaled(unit, f_g_n: float):
    """The unit-load solution scaled to F_g (homogeneity: (s dq, s dx) holds s w)."""
    from dataclasses import replace

    s = float(f_g_n)
    return replace(unit, tau_nm=s * unit.tau_nm, objective=s * s * unit.objective,
                   dq=s * unit.dq, dx=s * unit.dx, f_contacts=s * unit.f_contacts,
                   residual_force_n=s * unit.residual_force_n,
                   residual_torque_nm=s * unit.residual_torque_nm,
                   convex_objective=s * s * unit.convex_objective)


def _append_missing(l_rows: dict, status: str, sol=None) -> None:
    l_rows["tau_nm"].append(np.full(12, np.nan))
    l_rows["status"].append(status)
    for k in ("objective", "bound_ratio", "residual_force_n", "residual_torque_nm",
              "translation_mm", "rotation_deg"):
        l_rows[k].append(np.nan)
    l_rows["held"].append(False)
    l_rows["sim_verified"].append(False)


def _to_arrays(entry, cfg, grasps, g_rows, l_rows) -> dict:
    out = {"object_id": np.array(entry.object_id), "object_spec": np.array(entry.spec),
           "split": np.array(entry.split), "family": np.array(entry.family),
           "config_json": np.array(json.dumps(cfg.to_dict(), sort_keys=True))}
    widths = {"q_closed_rad": 12, "p_hand_object_m": 3, "quat_xyzw_object_hand": 4,
              "tau_nm": 12}
    for rows in (g_rows, l_rows):
        for k, v in rows.items():
            if k in widths:
                out[k] = np.asarray(v, dtype=np.float64).reshape(len(v), widths[k])
            elif k in ("grasp_status", "status", "source"):
                out[k] = np.asarray(v, dtype="<U200") if v else np.zeros(0, "<U1")
            elif k in ("held", "sim_verified"):
                out[k] = np.asarray(v, dtype=bool)
            elif k in ("label_grasp", "n_contacts", "n_sim_contacts", "grasp_group"):
                out[k] = np.asarray(v, dtype=np.int32)
            else:
                out[k] = np.asarray(v, dtype=np.float64)
    return out


#: Array fields every label shard has (``load_shard`` checks them).
LABEL_FIELDS = (
    "object_id", "object_spec", "split", "family", "config_json", "q_closed_rad",
    "p_hand_object_m", "quat_xyzw_object_hand", "f_g_max_n", "n_contacts", "n_sim_contacts",
    "closing_shift_mm", "grasp_group", "grasp_status", "label_grasp", "f_g_n", "tau_nm",
    "status", "objective", "bound_ratio", "residual_force_n", "residual_torque_nm", "held",
    "translation_mm", "rotation_deg", "sim_verified", "source", "summary_json", "grasps_json",
)

#: Fields a shard made with ``wrench_labels_per_grasp`` > 0 has besides ``LABEL_FIELDS`` (one
#: row per wrench label; ``wrench_grasp`` indexes the grasp fields, ``wrench_hand`` is [F; T]
#: in the hand frame, N and N m about the com).
WRENCH_FIELDS = (
    "wrench_grasp", "wrench_hand", "wrench_tau_nm", "wrench_status", "wrench_objective",
    "wrench_held", "wrench_translation_mm", "wrench_rotation_deg", "wrench_sim_verified",
)
