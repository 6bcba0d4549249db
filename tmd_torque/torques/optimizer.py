"""The one adapter of the Sec. III optimizer to both faces (paper Sec. III, Sec. V-A "ground
truth"; what the network of Sec. IV imitates).

For the hand pose h in the object frame, the joint angles q and a known object:

    grasp  = (T_object_hand from h; q),
    tau*   = argmin sum_j tau_j^2  s.t. Eqs. (1)-(5),  w = [F_g R_object_hand^T (0, 0, -1); 0],

contacts within 0.25 mm (``grasps.contacts.DEFAULT_THRESHOLD_M``; paper: 1 mm), their normals,
the contact Jacobian and the per-link friction
(``grasps.problem.problem_from_grasp``); gravity acts along -z of the object frame at its centre of
mass; ``solver.solve`` gives the minimal torques (``OptimizerSolver.solve_grasp``).

- Node face (``optimizer_predictor(object_spec)``, registry name ``optimizer``): the object is
  known by its spec (loaded once); needs the hand pose, no grid.
- Simulation face (``OptimizerTorques``): the shared adapter (``tmd_torque.torques.adapter``)
  gives q_closed, the actual hand pose at closing and the closed grasp's object. Option
  ``contacts="mujoco"`` (diagnostic variant that genuinely needs the simulator state): MuJoCo's
  own hand-object contacts of the closed grasp (``closed.contacts``: positions p_i and outward
  normals n_i in the hand frame), the Jacobian of the point p_i rigidly attached to the link l
  that carries it,

      J_i = (J_v,l - [p_i - p_l]x J_w,l) C          (Pinocchio frame Jacobian of link l, 16 -> 12),

  and the per-link friction x ``friction_factor``.

An infeasible grasp (no contacts, wrench not resistible, torque limits) raises
``OptimizerInfeasibleError`` (a ``ValueError``) naming the reason: no torques are invented.
Pinocchio, clarabel and scipy are imported on first use, not with this module's callers'
registry.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from tmd_torque.torques.adapter import PredictorSource
from tmd_torque.torques.protocol import Predictor

CONTACT_MODES = ("model", "mujoco")


class OptimizerInfeasibleError(ValueError):
    """The optimizer found no torques for the grasp and F_g; ``reason`` is the solver's."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


def _friction_safety_factor() -> float:
    from tmd_torque.hand.friction import FRICTION_SAFETY_FACTOR

    return FRICTION_SAFETY_FACTOR


def mujoco_contact_problem(closed, kin, *, mu: float | None = None,
                           friction_factor: float | None = None,
                           k_n_per_m: float | None = None):
    """The elastic problem on MuJoCo's contacts of ``closed`` (module docstring).

    Returns (problem, g_dir_hand = R_object_hand^T [0, 0, -1], link name of each contact).
    ``friction_factor`` / ``k_n_per_m`` None: ``FRICTION_SAFETY_FACTOR`` / ``DEFAULT_K_N_PER_M``."""
    from scipy.spatial.transform import Rotation

    from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM
    from tmd_torque.hand.friction import contact_mu
    from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, GraspProblem

    friction_factor = _friction_safety_factor() if friction_factor is None else friction_factor
    k_n_per_m = DEFAULT_K_N_PER_M if k_n_per_m is None else k_n_per_m
    cs = [c for c in closed.contacts if kin.has_link(c.body)]
    p = np.array([c.p_hand_m for c in cs], dtype=float).reshape(-1, 3)
    n = np.array([c.n_hand for c in cs], dtype=float).reshape(-1, 3)
    if len(cs):
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    J = kin.point_jacobian(closed.q_closed_rad, [c.body for c in cs], p)
    R_oh = Rotation.from_quat(closed.quat_xyzw_object_hand).as_matrix()
    com_hand = R_oh.T @ (np.asarray(closed.obj.com_object_m, dtype=float)
                         - np.asarray(closed.p_object_hand_m, dtype=float))
    links = [c.body for c in cs]
    mu_c = contact_mu(links, kin.hand, friction_factor) if mu is None else float(mu)
    problem = GraspProblem(p, n, J, com_hand, TAU_MIN_NM, TAU_MAX_NM, k_n_per_m, mu_c)
    return problem, R_oh.T @ np.array([0.0, 0.0, -1.0]), links


class OptimizerSolver:
    """The optimizer's settings and the one path (grasp, object, F_g) -> solution.

    Args:
        options: ``solver.SolverOptions`` (default ``SolverOptions()``).
        seed: seed of the solver's generator (a fresh ``default_rng(seed)`` per solve, so the
            result is deterministic).
        mu: one friction coefficient for all contacts; None: per-link friction x
            ``friction_factor`` (``hand.friction``).
        friction_factor: the conservative factor on the simulated friction (None: the default
            ``hand.friction.FRICTION_SAFETY_FACTOR``).
        gap_window_m: None (default): contacts within the 0.25 mm threshold, touching; a
            window (m, e.g. ``grasps.contacts.DEFAULT_GAP_WINDOW_M``): every potential point
            within it with its gap, the continuous contact model (``grasps.contacts``).
        k_n_per_m: contact stiffness of the plan (N/m; None: ``model.DEFAULT_K_N_PER_M``); it
            matters with gaps or joint stiffness only (``optimizer.model``, Eq. 5a).
        joint_stiffness_nm_per_rad: None (default): the paper's tau = J^T f; K_p (N m/rad): the
            torques to command through the joint impedance controller, tau_c = J^T f + K_p dq
            (``optimizer.model``, Eq. 2a).
        displacement_bounds: None (default): free displacements; a
            ``optimizer.model.DisplacementBounds``: the box (3b) on the plan's (dq, dx).
    """

    def __init__(self, options=None, seed: int = 0, mu: float | None = None,
                 friction_factor: float | None = None, kin=None, record_links: bool = False,
                 gap_window_m: float | None = None, k_n_per_m: float | None = None,
                 joint_stiffness_nm_per_rad=None, displacement_bounds=None):
        from tmd_torque.hand.kinematics import HandKinematics
        from tmd_torque.optimizer.model import validate_joint_stiffness
        from tmd_torque.optimizer.solver import SolverOptions

        self.options = options or SolverOptions()
        self.seed = int(seed)
        self.mu = mu
        self.friction_factor = float(_friction_safety_factor() if friction_factor is None
                                     else friction_factor)
        self.kin = kin if kin is not None else HandKinematics()
        self.gap_window_m = None if gap_window_m is None else float(gap_window_m)
        self.k_n_per_m = k_n_per_m
        validate_joint_stiffness(joint_stiffness_nm_per_rad, 12)  # one-line ValueError
        self.joint_stiffness_nm_per_rad = joint_stiffness_nm_per_rad
        from tmd_torque.optimizer.model import DisplacementBounds

        if displacement_bounds is not None and not isinstance(displacement_bounds,
                                                              DisplacementBounds):
            raise ValueError(f"displacement_bounds must be a DisplacementBounds or None, got "
                             f"{displacement_bounds!r}")
        self.displacement_bounds = displacement_bounds
        #: with ``record_links``, each solve of a grasp also finds the link of each contact
        self.record_links = bool(record_links)
        #: the solution of the latest solve (for reports) and the link of each of its contacts
        self.last_solution = None
        self.last_link_names: list[str] | None = None

    def problem_grasp(self, grasp, obj):
        """(problem, gravity direction (hand frame), link of each contact or None without
        ``record_links``) of ``grasp``."""
        from tmd_torque.grasps.problem import problem_from_grasp

        kw = {} if self.k_n_per_m is None else {"k_n_per_m": float(self.k_n_per_m)}
        problem, g_dir = problem_from_grasp(
            grasp, obj, self.kin, mu=self.mu, friction_factor=self.friction_factor,
            gap_window_m=self.gap_window_m,
            joint_stiffness_nm_per_rad=self.joint_stiffness_nm_per_rad,
            displacement_bounds=self.displacement_bounds, **kw)
        links = None
        if self.record_links:
            from tmd_torque.grasps.contacts import grasp_contacts

            links = list(grasp_contacts(grasp, obj, self.kin,
                                        gap_window_m=self.gap_window_m).link_names)
        return problem, g_dir, links

    def solve_problem(self, problem, g_dir, links, f_g_n: float):
        """The solver's ``Solution`` of ``problem`` for F_g (N), feasible or not."""
        from tmd_torque.optimizer.model import gravity_wrench
        from tmd_torque.optimizer.solver import solve

        sol = solve(problem, gravity_wrench(f_g_n, g_dir), np.random.default_rng(self.seed),
                    self.options)
        self.last_solution, self.last_link_names = sol, None if links is None else list(links)
        return sol

    def solve_grasp(self, grasp, obj, f_g_n: float):
        return self.solve_problem(*self.problem_grasp(grasp, obj), f_g_n)

    @staticmethod
    def torques(sol, f_g_n: float, obj_name: str) -> np.ndarray:
        """tau* of a solution, or ``OptimizerInfeasibleError``."""
        if sol.status != "optimal":
            raise OptimizerInfeasibleError(
                f"optimizer: no torques hold F_g = {float(f_g_n):g} N for this grasp of "
                f"{obj_name} ({sol.reason}; {len(sol.f_contacts)} planned contacts)",
                sol.reason)
        return np.array(sol.tau_nm, dtype=float)

    def grasp_of(self, inp, obj):
        """The grasp of the Eq. (7) inputs: hand pose h and q on ``obj``."""
        from scipy.spatial.transform import Rotation

        from tmd_torque.grasps.format import Grasp

        if inp.p_object_hand_m is None or inp.quat_xyzw_object_hand is None:
            raise ValueError("the optimizer predictor needs the hand pose in the object frame")
        R = Rotation.from_quat(inp.quat_xyzw_object_hand).as_matrix()  # noqa: N806
        return Grasp(object_spec=obj.spec, p_object_hand_m=inp.p_object_hand_m,
                     quat_xyzw_object_hand=inp.quat_xyzw_object_hand, q_rad=inp.q_rad,
                     approach_dir_object=R[:, 2])

    def as_predictor(self, obj=None, description: str = "") -> Predictor:
        """The ``Predictor`` named ``optimizer``: on ``obj``, or (None) on the input's object."""

        def fn(inp) -> np.ndarray:
            o = obj if obj is not None else inp.obj
            if o is None:
                raise ValueError("the optimizer predictor needs the object")
            sol = self.solve_grasp(self.grasp_of(inp, o), o, inp.f_g_n)
            return self.torques(sol, inp.f_g_n, o.name)

        return Predictor("optimizer", fn, needs_hand_pose=True, needs_grid=False,
                         needs_object=obj is None, description=description or
                         "paper Sec. III optimizer (Eqs. 1-6) on the known object: contacts "
                         "within 0.25 mm, per-link friction, minimal torques")


def _solver_options(solver_options: dict):
    from tmd_torque.optimizer.solver import SolverOptions

    known = {f.name for f in fields(SolverOptions)}
    unknown = sorted(set(solver_options) - known)
    if unknown:
        raise ValueError(f"unknown solver option(s) {unknown}; known: {sorted(known)}")
    return SolverOptions(**solver_options)


def optimizer_predictor(object_spec: str, *, seed: int = 0, mu: float | None = None,
                        friction_factor: float | None = None, **solver_options) -> Predictor:
    """The node's ``Predictor`` named ``optimizer`` for the object ``object_spec``.

    Args:
        object_spec: the object (``tmd_torque.objects.load_object`` spec), loaded once here.
        seed: seed of the solver's generator (a fresh ``default_rng(seed)`` per prediction).
        mu, friction_factor: friction (``grasps.problem.problem_from_grasp``).
        **solver_options: fields of ``solver.SolverOptions`` (e.g. ``max_iter=0``).

    Raises:
        ValueError: unknown solver option or malformed spec; FileNotFoundError: missing mesh.
    """
    from tmd_torque.objects import load_object

    if not isinstance(object_spec, str) or not object_spec.strip():
        raise ValueError(f"object_spec must be a non-empty string, got {object_spec!r}")
    options = _solver_options(solver_options)
    obj = load_object(object_spec)
    core = OptimizerSolver(options, seed=seed, mu=mu, friction_factor=friction_factor)
    return core.as_predictor(obj, description=(
        f"paper Sec. III optimizer (Eqs. 1-6) on known object {obj.spec}: "
        "contacts within 0.25 mm, per-link friction, minimal torques"))


class OptimizerTorques(OptimizerSolver, PredictorSource):
    """Torque source ``optimizer``: the Sec. III optimum for the closed grasp and F_g.

    Args: those of ``OptimizerSolver``, and ``contacts``: ``"model"`` (paper Sec. IV-B,
    default: the hand's potential contact points within 0.25 mm, closest-point normals, through
    the shared adapter) or ``"mujoco"`` (MuJoCo's contacts of the closed grasp; module
    docstring); ``gap_window_m`` (``OptimizerSolver``): the continuous contact model;
    ``joint_stiffness_nm_per_rad`` (``OptimizerSolver``): a fixed K_p of Eq. 2a (the source
    ``optimizer_kp`` takes the evaluation's own, ``OptimizerKpTorques``). With
    ``contacts="mujoco"`` K_p must be None.
    """

    def __init__(self, options=None, seed: int = 0, mu: float | None = None,
                 friction_factor: float | None = None, contacts: str = "model",
                 gap_window_m: float | None = None, k_n_per_m: float | None = None,
                 joint_stiffness_nm_per_rad=None, displacement_bounds=None):
        if contacts not in CONTACT_MODES:
            raise ValueError(f"contacts must be one of {CONTACT_MODES}, got {contacts!r}")
        if gap_window_m is not None and contacts != "model":
            raise ValueError("gap_window_m applies to contacts='model' only")
        if joint_stiffness_nm_per_rad is not None and contacts != "model":
            raise ValueError("joint_stiffness_nm_per_rad applies to contacts='model' only")
        if displacement_bounds is not None and contacts != "model":
            raise ValueError("displacement_bounds applies to contacts='model' only")
        OptimizerSolver.__init__(self, options, seed=seed, mu=mu,
                                 friction_factor=friction_factor, record_links=True,
                                 gap_window_m=gap_window_m, k_n_per_m=k_n_per_m,
                                 joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
                                 displacement_bounds=displacement_bounds)
        PredictorSource.__init__(self, self.as_predictor())
        self.contacts = contacts

    def problem_closed(self, closed):
        """(problem, gravity direction (hand frame), link of each contact) of the closed grasp."""
        if self.contacts == "model":
            inp = self.prediction_input(closed, 0.0)
            return self.problem_grasp(self.grasp_of(inp, closed.obj), closed.obj)
        return mujoco_contact_problem(closed, self.kin, mu=self.mu,
                                      friction_factor=self.friction_factor)

    def solve_closed(self, closed, f_g_n: float):
        """The solver's ``Solution`` for the closed grasp and F_g (N), feasible or not."""
        return self.solve_problem(*self.problem_closed(closed), f_g_n)

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        if self.contacts == "model":
            return PredictorSource.__call__(self, closed, f_g_n)
        return self.torques(self.solve_closed(closed, f_g_n), f_g_n, closed.obj.name)


class OptimizerKpTorques(OptimizerTorques):
    """Torque source ``optimizer_kp``: ``OptimizerTorques`` whose torques are the ones to
    command through the joint impedance controller, tau_c = J^T f + K_p dq (``optimizer.model``,
    Eq. 2a), with the controller's own k_p: that of the ``SimSettings`` the evaluation runs with
    (``set_sim_settings``, called by ``sim.evaluate`` before each grasp), or ``k_p_nm_per_rad``
    given here; without either it refuses to plan (``ValueError``) rather than guess the
    controller. ``gap_window_m``: the continuous contact model as ``optimizer_gap`` (sources
    ``optimizer_gap_kp``, ``optimizer_gap_w<mm>_kp``)."""

    def __init__(self, options=None, seed: int = 0, mu: float | None = None,
                 friction_factor: float | None = None, gap_window_m: float | None = None,
                 k_n_per_m: float | None = None, k_p_nm_per_rad: float | None = None):
        if k_n_per_m is not None and not (np.isfinite(k_n_per_m) and k_n_per_m > 0):
            raise ValueError(f"k_n_per_m must be finite and > 0, got {k_n_per_m!r}")
        OptimizerTorques.__init__(self, options, seed=seed, mu=mu,
                                  friction_factor=friction_factor, contacts="model",
                                  gap_window_m=gap_window_m, k_n_per_m=k_n_per_m,
                                  joint_stiffness_nm_per_rad=k_p_nm_per_rad)

    def problem_grasp(self, grasp, obj):
        if self.joint_stiffness_nm_per_rad is None:
            raise ValueError("optimizer_kp plans with the controller's k_p: call "
                             "set_sim_settings(settings) first (sim.evaluate does)")
        return OptimizerTorques.problem_grasp(self, grasp, obj)

    def set_sim_settings(self, settings) -> None:
        """Plan with the k_p (N m/rad) of ``settings`` (a ``sim.settings.SimSettings``)."""
        from tmd_torque.optimizer.model import validate_joint_stiffness

        kp = float(settings.k_p_nm_per_rad)
        validate_joint_stiffness(kp, 12)
        self.joint_stiffness_nm_per_rad = kp


class OptimizerGapTorques(OptimizerTorques):
    """Torque source ``optimizer_gap``: ``OptimizerTorques`` on the continuous contact model,
    every potential point within ``grasps.contacts.DEFAULT_GAP_WINDOW_M`` with its gap (the
    comparison of the two contact models on the same closed grasps, docs/GROUND_TRUTH.md);
    ``optimizer_gap_k<k>`` plans with the stiffness k (N/m); ``displacement_bounds`` (a
    ``optimizer.model.DisplacementBounds``): the box (3b) on the plan's displacements
    (sources ``optimizer_gap_bounded``, ``optimizer_gap[_w<mm>]_dq<deg>[_dv<mm>][_dw<deg>]``)."""

    def __init__(self, options=None, seed: int = 0, mu: float | None = None,
                 friction_factor: float | None = None, gap_window_m: float | None = None,
                 k_n_per_m: float | None = None, displacement_bounds=None):
        from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M

        if k_n_per_m is not None and not (np.isfinite(k_n_per_m) and k_n_per_m > 0):
            raise ValueError(f"k_n_per_m must be finite and > 0, got {k_n_per_m!r}")
        OptimizerTorques.__init__(self, options, seed=seed, mu=mu,
                                  friction_factor=friction_factor, contacts="model",
                                  gap_window_m=DEFAULT_GAP_WINDOW_M if gap_window_m is None
                                  else gap_window_m, k_n_per_m=k_n_per_m,
                                  displacement_bounds=displacement_bounds)


#: k_p (N m/rad) of the evaluation's joint impedance controller (``SimSettings``' default) and
#: the torque error (N m) a plan may leave to it: the paper's tau = J^T f (Eq. 2) neglects the
#: controller's spring torque K_p dq of Eq. (2a), so a plan whose joints move by dq needs
#: k_p dq_j more (or less) command than it says; |dq_j| <= TAU_ERROR_NM / k_p keeps that error
#: within 0.1 N m (10 % of the smallest torque limit, 1 N m; the labels' mean |tau_j| is
#: ~0.25 N m): 0.02 rad = 1.15 deg. docs/GROUND_TRUTH.md section 17.
BOUND_K_P_NM_PER_RAD = 5.0
BOUND_TAU_ERROR_NM = 0.1
#: the object's translation and rotation against the hand, per axis: MuJoCo's hand-object
#: contacts of closed grasps sit at a median depth of 0.54 mm (docs/GROUND_TRUTH.md section
#: 11), the scale of relative motion its soft contacts allow; 0.5 mm, and 1 deg (0.5-0.9 mm at
#: the 3-5 cm levers of the contacts)
BOUND_DV_M = 0.5e-3
BOUND_DW_RAD = float(np.radians(1.0))


def default_displacement_bounds():
    """The box (3b) of the source ``optimizer_gap_bounded``: |dq_j| <= 0.1 N m / 5 N m/rad
    (0.02 rad), |dv| <= 0.5 mm, |dw| <= 1 deg (constants above, reasons there)."""
    from tmd_torque.optimizer.model import DisplacementBounds

    return DisplacementBounds(BOUND_TAU_ERROR_NM / BOUND_K_P_NM_PER_RAD, BOUND_DV_M,
                              BOUND_DW_RAD)


class OptimizerGapBoundedTorques(OptimizerGapTorques):
    """Torque source ``optimizer_gap_bounded``: ``OptimizerGapTorques`` (the 3 mm window) with
    the box (3b) ``default_displacement_bounds()`` on the plan's displacements, so that a gap
    engages only where the plan can close it within small displacements."""

    def __init__(self, options=None, seed: int = 0, mu: float | None = None,
                 friction_factor: float | None = None, gap_window_m: float | None = None,
                 k_n_per_m: float | None = None, displacement_bounds=None):
        OptimizerGapTorques.__init__(
            self, options, seed=seed, mu=mu, friction_factor=friction_factor,
            gap_window_m=gap_window_m, k_n_per_m=k_n_per_m,
            displacement_bounds=(default_displacement_bounds() if displacement_bounds is None
                                 else displacement_bounds))
