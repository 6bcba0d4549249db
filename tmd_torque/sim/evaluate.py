"""Simulated validation of the torques (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7): the runner.

Per grasp i of the grasp set (``tmd_torque.data.grasp_sets``; visited round-robin over the
objects, ``round_robin``):

1.-3. ``tmd_torque.sim.protocol.close_and_bound`` (the step the label generator shares): close
   the grasp in the MuJoCo protocol (object pose noise seed ``seed + i``); F_g^max of the CLOSED
   grasp (``tmd_torque.optimizer.fg_max``: the elastic optimizer, per-link friction, gravity
   along -z of the object frame; generator ``default_rng([seed, i])``, no wall-time budget by
   default, so that it does not depend on the machine's load); grasps with F_g^max < 0.1 N are
   skipped (recorded as skipped; the paper's U(0.1 N, ...) is empty); F_g ~ U(0.1 N, min(20 N,
   F_g^max)) from ``default_rng([seed, i, 1])`` (paper Sec. IV-B).
4. For every method (torque source: ``optimizer``, ``baseline-constant``, ``baseline-scaled``,
   the network...): tau = source(closed, F_g); Eq. (8) set-points from the closed state; then
   * the hold at F_g: broke?, translation |c_1 - c_0| (mm), rotation angle(R_0^T R_1) (deg)
     (Sec. V-C; deviations are reported for grasps that hold at F_g only);
   * F'_g (Sec. V-B) = the largest tested F' in {0, 0.5, ..., <= F_g + 10 N} at which the grasp
     does not break. Scanned from the top down, stopping at the first F' that holds: this is
     exactly the maximum over all tested forces (every weight phase starts from the same saved
     state, so the runs are independent) and costs one full hold plus short breaking runs
     (``stop_at_break``). F'_g - F_g of grasps that hold the whole interval is collected at
     +10 N (paper Fig. 5); a grasp that breaks even at F' = 0 gets F'_g - F_g = -F_g.
   An optimizer that finds no torques (``OptimizerInfeasibleError``) is recorded as such.
   With a sensor-noise level (``EvalConfig.sensor_noise``, ``tmd_torque.perception.noise``)
   every source that perceives (the network sources) is told the grasp's seed (seed, i) before
   it runs (``set_sensor_noise``): its q, hand pose and grid are perturbed by draws from
   ``default_rng([seed, i, 2, k])``, the same for every source of the grasp; the optimizer (the
   oracle) and the baselines get the exact state. Level ``none`` changes nothing.
5. Results go to ``results.json`` in the output folder after every grasp
   (``tmd_torque.sim.results``: atomic, resumable, sources can be added later).

Engine: one runner over an executor of ``tmd_torque.parallel``: ``SerialExecutor`` (this
process) or ``RayExecutor`` (one Ray task per grasp on a local instance with ``workers`` CPUs or
the cluster at ``address``; a task whose worker dies is retried, an exception inside a task
stops the run after the results so far are written). Per process the torque sources and the
objects are built once and reused (the network's session, the completed single-view SDFs of
``network-observed``). A grasp's record depends only on (grasp, index, configuration), not on
the engine, the worker or the order of completion. The grasps are submitted in ``round_robin``
order, at most ``n_grasps - evaluated`` at a time, so the set of evaluated grasps is the same
on every engine. Statistics and tables: ``tmd_torque.sim.report``; plots:
``tmd_torque.sim.figures``.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from tmd_torque import parallel
from tmd_torque.grasps.format import Grasp
from tmd_torque.sim.results import ResultsStore, grasp_fingerprint, refresh_changed_sources
from tmd_torque.sim.settings import SimSettings, drop_unset_pedestal

log = logging.getLogger(__name__)

METHODS = ("optimizer", "baseline-constant", "baseline-scaled")


@dataclass(frozen=True)
class EvalConfig:
    """Settings of ``evaluate`` (module docstring). Forces in N."""

    methods: tuple[str, ...] = METHODS
    seed: int = 0
    f_g_min_n: float = 0.1
    f_g_cap_n: float = 20.0
    step_n: float = 0.5
    extra_n: float = 10.0
    fg_max_solves: int = 10
    #: wall-time budget of F_g^max (s); None (default): none, so that a grasp's F_g^max and F_g
    #: do not depend on the machine's load (fg_max's own default is 5 s)
    fg_max_time_s: float | None = None
    settings: SimSettings = field(default_factory=SimSettings)
    #: the sensor-noise level of the perceiving sources (``perception.noise.LEVELS``)
    sensor_noise: str = "none"
    #: the load direction of F_g^max (``protocol.close_and_bound``'s ``gravity``): ``object``
    #: (the paper's object -z) or ``world`` (world -z at closing)
    gravity: str = "object"

    def __post_init__(self):
        from tmd_torque.perception.noise import SensorNoise

        SensorNoise.from_level(self.sensor_noise)  # one-line ValueError naming the levels
        from tmd_torque.sim.protocol import GRAVITY_MODES

        if self.gravity not in GRAVITY_MODES:
            raise ValueError(f"EvalConfig.gravity must be one of {GRAVITY_MODES}, "
                             f"got {self.gravity!r}")
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise ValueError("methods must be a non-empty list of distinct torque sources")
        for name in ("f_g_min_n", "f_g_cap_n", "step_n", "extra_n"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"EvalConfig.{name} must be a positive number, got {v!r}")
        if self.f_g_cap_n <= self.f_g_min_n or self.fg_max_solves < 1:
            raise ValueError("need f_g_cap_n > f_g_min_n and fg_max_solves >= 1")
        if self.fg_max_time_s is not None and not self.fg_max_time_s > 0:
            raise ValueError("fg_max_time_s must be > 0 or None")

    @property
    def noise(self):
        """The ``SensorNoise`` of ``sensor_noise``."""
        from tmd_torque.perception.noise import SensorNoise

        return SensorNoise.from_level(self.sensor_noise)

    def to_dict(self) -> dict:
        """The configuration recorded in the results; with a sensor-noise level other than
        ``none``, ``sensor_noise`` holds the level's parameters (``SensorNoise.to_dict``);
        without one there is no such key (results made before the noise model resume); the
        same for the pedestal's settings without a pedestal (``settings.drop_unset_pedestal``)."""
        d = asdict(self)
        d["settings"] = drop_unset_pedestal(d["settings"])
        d["methods"] = list(self.methods)
        if self.gravity == "object":  # results made before the option resume
            del d["gravity"]
        if self.sensor_noise == "none":
            del d["sensor_noise"]
        else:
            d["sensor_noise"] = self.noise.to_dict()
        return d


def round_robin(grasps: list[Grasp]) -> list[int]:
    """Indices of ``grasps`` interleaved over their objects (first of each object, second...)."""
    by_obj: dict[str, list[int]] = collections.OrderedDict()
    for i, g in enumerate(grasps):
        by_obj.setdefault(g.object_spec, []).append(i)
    lists = list(by_obj.values())
    out = []
    for k in range(max((len(v) for v in lists), default=0)):
        out += [v[k] for v in lists if k < len(v)]
    return out


def f_prime_top_down(sim, forces_n: list[float]) -> tuple[float | None, int]:
    """(F'_g, number of weight phases run): the largest force in ``forces_n`` that holds."""
    for k, f in enumerate(sorted(forces_n, reverse=True)):
        if not sim.hold(f).broke:
            return float(f), k + 1
    return None, len(forces_n)


def object_fields(grasp: Grasp) -> dict:
    """object_id, split and family of a grasp: from its meta (``test_grasp_set``), else the
    spec (family = the spec's kind before ``:``, e.g. ``ycb``; object id = the spec)."""
    spec = grasp.object_spec
    return {"object_id": str(grasp.meta.get("object_id") or spec),
            "split": grasp.meta.get("split"),
            "family": str(grasp.meta.get("family") or spec.split(":", 1)[0].split(";", 1)[0])}


def evaluate_grasp(grasp: Grasp, obj, index: int, cfg: EvalConfig, sources: dict) -> dict:
    """Steps 1-4 of the module docstring for one grasp; returns its JSON record."""
    from tmd_torque.sim.protocol import close_and_bound, sweep_forces_n

    t0 = time.perf_counter()
    # F_g from a stream of its own: it does not depend on how many draws F_g^max's search made
    b = close_and_bound(grasp, obj, seed=cfg.seed + index, settings=cfg.settings,
                        kin=getattr(sources.get("optimizer"), "kin", None),
                        fg_max_rng=np.random.default_rng([cfg.seed, index]),
                        f_g_rng=np.random.default_rng([cfg.seed, index, 1]),
                        f_g_min_n=cfg.f_g_min_n, f_g_cap_n=cfg.f_g_cap_n,
                        fg_max_solves=cfg.fg_max_solves, fg_max_time_s=cfg.fg_max_time_s,
                        gravity=cfg.gravity)
    sim, closed, problem, fm = b.sim, b.closed, b.problem, b.fg_max
    rec = {"index": index, "object_spec": grasp.object_spec, **object_fields(grasp),
           "n_contacts": problem.n_contacts,
           "n_sim_contacts": len(closed.contacts), "f_g_max_n": fm.f_g_max_n
           if math.isfinite(fm.f_g_max_n) else None, "f_g_max_unbounded":
           bool(math.isinf(fm.f_g_max_n)), "closed": closed.summary()}
    if b.f_g_n is None:
        rec.update(skipped=f"F_g^max = {fm.f_g_max_n:.3g} N < {cfg.f_g_min_n} N "
                           f"({fm.message or 'torque limits'})",
                   wall_time_s=time.perf_counter() - t0)
        return rec
    f_g = b.f_g_n
    forces = sweep_forces_n(f_g, cfg.step_n, cfg.extra_n)
    rec.update(f_g_n=f_g, skipped=None, methods={})
    noise = cfg.noise
    for name, source in sources.items():
        set_settings = getattr(source, "set_sim_settings", None)
        if set_settings is not None:  # sources that plan with the controller's k_p
            set_settings(cfg.settings)
        set_noise = getattr(source, "set_sensor_noise", None)
        if set_noise is not None:  # the cached sources are reused: set (or clear) every time
            set_noise(noise, (cfg.seed, index))
        t1 = time.perf_counter()
        try:
            tau = np.asarray(source(closed, f_g), dtype=float)
        except ValueError as exc:
            rec["methods"][name] = {"error": str(exc)}
            continue
        tau_cmd, _ = sim.apply_torques(tau)
        h = sim.hold(f_g)
        f_prime, n_holds = f_prime_top_down(sim, forces)
        held_all = f_prime is not None and f_prime >= forces[-1]
        dev = (cfg.extra_n if held_all else
               (f_prime if f_prime is not None else 0.0) - f_g)
        rec["methods"][name] = {
            "tau_nm": [float(v) for v in tau], "tau_cmd_nm": [float(v) for v in tau_cmd],
            "broke_at_f_g": h.broke, "translation_mm": h.translation_mm,
            "rotation_deg": h.rotation_deg, "max_drop_mm": h.max_drop_mm,
            "f_prime_n": f_prime, "held_whole_interval": held_all,
            "f_prime_minus_f_g_n": float(dev), "n_weight_phases": n_holds + 1,
            "wall_time_s": time.perf_counter() - t1,
        }
        compute = getattr(source, "last_compute_s", None)  # the network's inference time
        if isinstance(compute, float) and math.isfinite(compute):
            rec["methods"][name]["compute_s"] = compute
    rec["warnings"] = list(sim.warnings)
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def check_sources(methods) -> dict:
    """One instance per source name (raises ValueError naming a source that cannot be built,
    e.g. ``network`` without shipped weights), before any grasp is run."""
    from tmd_torque.torques import get_torque_source

    return {name: get_torque_source(name) for name in methods}


#: per process: torque sources by name and objects by spec, built once (module docstring)
_SOURCES: dict = {}
_OBJECTS: dict = {}
_MAX_CACHED_OBJECTS = 64


def evaluate_task(grasp: Grasp, index: int, cfg: EvalConfig, methods: tuple[str, ...]) -> dict:
    """One task of the runner: ``evaluate_grasp`` of ``methods`` with the process's cached
    sources and objects; ``{"index", "record", "pid"}``."""
    from tmd_torque.objects import load_object
    from tmd_torque.torques import get_torque_source

    for m in methods:
        if m not in _SOURCES:
            _SOURCES[m] = get_torque_source(m)
    spec = grasp.object_spec
    if spec not in _OBJECTS:
        if len(_OBJECTS) >= _MAX_CACHED_OBJECTS:
            _OBJECTS.pop(next(iter(_OBJECTS)))
        _OBJECTS[spec] = load_object(spec)
    rec = evaluate_grasp(grasp, _OBJECTS[spec], index, cfg, {m: _SOURCES[m] for m in methods})
    return {"index": index, "record": rec, "pid": os.getpid()}


def evaluate(grasps: list[Grasp], out_dir, *, n_grasps: int = 100,
             config: EvalConfig | None = None, max_wall_s: float | None = None,
             log_every_s: float = 30.0, executor=None, progress: bool = False) -> dict:
    """Run the evaluation (module docstring) into ``out_dir``; returns the results document.

    Grasps are visited in ``round_robin`` order until ``n_grasps`` have been evaluated (skipped
    ones do not count) or ``max_wall_s`` seconds passed (then it stops after the grasps under
    way; rerun to resume). A results file of a different configuration raises ``ValueError``;
    one of the same configuration with fewer sources gets the missing sources added per grasp.

    ``executor``: ``parallel.SerialExecutor()`` (default) or ``parallel.RayExecutor(workers,
    address)`` (entered here); the driver writes each result into results.json as it arrives.
    Every call appends ``{engine, workers, address, n_new, wall_s, ...}`` to ``doc["runs"]``.
    """
    cfg = config or EvalConfig()
    if n_grasps < 1:
        raise ValueError(f"n_grasps must be >= 1, got {n_grasps}")
    executor = executor or parallel.SerialExecutor()
    store = ResultsStore.open(out_dir, cfg.to_dict())
    sources = check_sources(cfg.methods)
    refresh_changed_sources(store.doc, sources)
    store.forget_changed_grasps({i: grasp_fingerprint(g) for i, g in enumerate(grasps)})
    # this process's tasks use the sources just built (the Ray workers build their own)
    _SOURCES.update(sources)
    methods = tuple(cfg.methods)
    todo = collections.deque(i for i in round_robin(grasps) if store.missing(i, methods))
    with executor as ex:
        run = store.start_run(ex.engine, ex.n_workers, ex.address)
        t0 = t_log = time.monotonic()
        state = {"inflight": 0, "stop": False, "t_log": t_log}
        pids: set = set()
        bar = _progress_bar(progress, n_grasps, store.n_evaluated(methods))

        def feed():
            if state["stop"] or not todo \
                    or store.n_evaluated(methods) + state["inflight"] >= n_grasps:
                return None
            if max_wall_s is not None and time.monotonic() - t0 > max_wall_s:
                log.info("evaluate: wall-time budget of %.0f s used, finishing the grasps "
                         "under way (rerun to resume)", max_wall_s)
                state["stop"] = True
                return None
            i = todo.popleft()
            state["inflight"] += 1
            return (grasps[i], i, cfg, store.missing(i, methods))

        def on_result(_args, res):
            state["inflight"] -= 1
            pids.add(res["pid"])
            store.record(res["index"], res["record"])
            if bar is not None and not res["record"].get("skipped"):
                bar.update(1)
            now = time.monotonic()
            if now - state["t_log"] > log_every_s:
                state["t_log"] = now
                log.info("evaluate: %d/%d grasps evaluated (%d visited), %.0f s",
                         store.n_evaluated(methods), n_grasps, len(store.doc["grasps"]),
                         now - t0)

        try:
            ex.run(evaluate_task, feed, on_result)
        except parallel.TaskError as exc:  # a bug in a task, not a grasp the sources refuse
            store.finish()
            i = exc.task_args[1]
            raise RuntimeError(f"evaluate: grasp {i} failed in its task: {exc.__cause__}"
                               ) from exc.__cause__
        finally:
            if bar is not None:
                bar.close()
        if ex.engine != "serial":
            run["n_worker_processes"] = len(pids)
        store.finish()
    log.info("evaluate (%s, %d workers): %d grasps evaluated, %d skipped, %d new records, "
             "%.0f s this run", run["engine"], run["workers"], store.n_evaluated(methods),
             store.n_skipped, run["n_new"], time.monotonic() - t0)
    return store.doc


def _progress_bar(progress: bool, total: int, initial: int):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=min(initial, total), unit="grasp", desc="evaluate",
                dynamic_ncols=True)
