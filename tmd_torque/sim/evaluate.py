"""Simulated validation of the torques (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7) and grasp sets.

Evaluation (``evaluate``), per grasp i of the grasp set (round-robin over the objects):

1. Close the grasp in the MuJoCo protocol (``tmd_torque.sim.protocol.GraspSimulation.close``,
   object pose noise seed ``seed + i``).
2. F_g^max of the CLOSED grasp: ``tmd_torque.optimizer.fg_max`` (the elastic optimizer, per-link
   friction, gravity along -z of the object frame). Grasps with F_g^max < 0.1 N are skipped
   (recorded as skipped; the paper's interval U(0.1 N, ...) is empty for them).
3. F_g ~ U(0.1 N, min(20 N, F_g^max)) from ``default_rng([seed, i])`` (paper Sec. IV-B).
4. For every method (torque source: ``optimizer``, ``baseline-constant``, ``baseline-scaled``):
   tau = source(closed, F_g); Eq. (8) set-points from the closed state; then
   * the hold at F_g: broke?, translation |c_1 - c_0| (mm), rotation angle(R_0^T R_1) (deg)
     (Sec. V-C; deviations are reported for grasps that hold at F_g only);
   * F'_g (Sec. V-B) = the largest tested F' in {0, 0.5, ..., <= F_g + 10 N} at which the grasp
     does not break. Scanned from the top down, stopping at the first F' that holds: this is
     exactly the maximum over all tested forces (every weight phase starts from the same saved
     state, so the runs are independent) and costs one full hold plus short breaking runs
     (``stop_at_break``). F'_g - F_g of grasps that hold the whole interval is collected at
     +10 N (paper Fig. 5); a grasp that breaks even at F' = 0 gets F'_g - F_g = -F_g.
   An optimizer that finds no torques (``OptimizerInfeasibleError``) is recorded as such.
5. Results go to ``results.json`` in the output folder after every grasp (atomic write); a rerun
   skips the grasps already in it (resumable). ``summary`` gives the quantiles; ``plots`` writes
   ``fig5_fprime_minus_fg.png`` (densities of F'_g - F_g per method, like Fig. 5) and
   ``fig7_translation_rotation.png`` (densities of translation and rotation, like Fig. 7).

Grasp set (``grasp_set``): a fixed, deterministic set of sampled grasps
-------------------------------------------------------------------------
Objects: ``n_procedural`` specs from ``tmd_torque.objects.procedural_family(default_rng(seed))``
plus the YCB objects ``ycb``; per object k the grasp sampler (``tmd_torque.grasps.sampler``,
``n_candidates`` candidates, generator ``default_rng([seed, k])``) and only grasps with
``min_contacts``..``max_contacts`` contacts (1 mm contacts of Sec. IV-B) are kept. Sampling costs
about 1-3 s per object (64 candidates); the set is cached in a grasp file and regenerated when
the file's recorded settings differ (``meta["grasp_set"]`` of every grasp).
"""

from __future__ import annotations

import collections
import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from tmd_torque.atomic import atomic_write, atomic_write_text
from tmd_torque.grasps.format import Grasp, load_grasps, save_grasps
from tmd_torque.sim.settings import SimSettings

log = logging.getLogger(__name__)

#: YCB objects of the default grasp set (graspable sizes for the hand).
DEFAULT_YCB = ("005_tomato_soup_can", "006_mustard_bottle", "010_potted_meat_can", "013_apple")


def grasp_set(path, *, seed: int = 2024, n_procedural: int = 14, ycb=DEFAULT_YCB,
              n_candidates: int = 64, min_contacts: int = 5, max_contacts: int = 40,
              regenerate: bool = False) -> list[Grasp]:
    """The fixed grasp set of the module docstring, cached in the grasp file ``path``."""
    from tmd_torque.grasps.sampler import sample_grasps
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object, procedural_family

    if not (1 <= min_contacts <= max_contacts) or n_candidates < 1 or n_procedural < 0:
        raise ValueError("need 1 <= min_contacts <= max_contacts, n_candidates >= 1, "
                         "n_procedural >= 0")
    path = Path(path)
    settings = {"seed": int(seed), "n_procedural": int(n_procedural), "ycb": list(ycb),
                "n_candidates": int(n_candidates), "min_contacts": int(min_contacts),
                "max_contacts": int(max_contacts)}
    if path.is_file() and not regenerate:
        grasps = load_grasps(path)
        if grasps and all(g.meta.get("grasp_set") == settings for g in grasps):
            return grasps
        log.info("%s: recorded settings differ, regenerating", path)
    specs = procedural_family(np.random.default_rng(seed), n_procedural)
    specs += [f"ycb:{name}" for name in ycb]
    kin = HandKinematics()
    out: list[Grasp] = []
    t0 = time.monotonic()
    for k, spec in enumerate(specs):
        obj = load_object(spec)
        grasps = sample_grasps(obj, np.random.default_rng([seed, k]), n_candidates, kin=kin)
        kept = [g for g in grasps if min_contacts <= g.meta["n_contacts"] <= max_contacts]
        for g in kept:
            g.meta["grasp_set"] = settings
            g.meta["object_index"] = k
        out += kept
        log.info("grasp set: object %d/%d %s: %d of %d grasps kept (%.0f s)", k + 1, len(specs),
                 spec, len(kept), len(grasps), time.monotonic() - t0)
    if not out:
        raise ValueError("the grasp sampler found no grasp with the requested contact counts")
    save_grasps(path, out)
    return out


# --- evaluation -----------------------------------------------------------------------------
METHODS = ("optimizer", "baseline-constant", "baseline-scaled")
RESULTS_NAME = "results.json"
RESULTS_FORMAT = "tmd_torque/sim-evaluate"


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
    settings: SimSettings = field(default_factory=SimSettings)

    def __post_init__(self):
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise ValueError("methods must be a non-empty list of distinct torque sources")
        for name in ("f_g_min_n", "f_g_cap_n", "step_n", "extra_n"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"EvalConfig.{name} must be a positive number, got {v!r}")
        if self.f_g_cap_n <= self.f_g_min_n or self.fg_max_solves < 1:
            raise ValueError("need f_g_cap_n > f_g_min_n and fg_max_solves >= 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["methods"] = list(self.methods)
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


def _atomic_json(path: Path, doc: dict) -> None:
    atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False))


def load_results(path) -> dict:
    """The results file of ``evaluate`` (ValueError if it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no results file {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON results file: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format") != RESULTS_FORMAT \
            or not isinstance(doc.get("grasps"), dict):
        raise ValueError(f"{path}: not a {RESULTS_FORMAT} results file")
    return doc


def evaluate_grasp(grasp: Grasp, obj, index: int, cfg: EvalConfig, sources: dict) -> dict:
    """Steps 1-4 of the module docstring for one grasp; returns its JSON record."""
    from tmd_torque.optimizer.fg_max import fg_max
    from tmd_torque.optimizer.from_grasp import problem_from_grasp
    from tmd_torque.sim.protocol import GraspSimulation, sweep_forces_n

    t0 = time.perf_counter()
    sim = GraspSimulation(grasp, obj, seed=cfg.seed + index, settings=cfg.settings)
    closed = sim.close()
    kin = getattr(sources.get("optimizer"), "kin", None)
    problem, g_dir = problem_from_grasp(closed.grasp_closed(), obj, kin)
    rng = np.random.default_rng([cfg.seed, index])
    fm = fg_max(problem, g_dir, rng, max_solves=cfg.fg_max_solves)
    rec = {"index": index, "object_spec": grasp.object_spec, "n_contacts": problem.n_contacts,
           "n_sim_contacts": len(closed.contacts), "f_g_max_n": fm.f_g_max_n
           if math.isfinite(fm.f_g_max_n) else None, "f_g_max_unbounded":
           bool(math.isinf(fm.f_g_max_n)), "closed": closed.summary()}
    if not fm.f_g_max_n >= cfg.f_g_min_n:
        rec.update(skipped=f"F_g^max = {fm.f_g_max_n:.3g} N < {cfg.f_g_min_n} N "
                           f"({fm.message or 'torque limits'})",
                   wall_time_s=time.perf_counter() - t0)
        return rec
    f_g = float(rng.uniform(cfg.f_g_min_n, min(cfg.f_g_cap_n, fm.f_g_max_n)))
    forces = sweep_forces_n(f_g, cfg.step_n, cfg.extra_n)
    rec.update(f_g_n=f_g, skipped=None, methods={})
    for name, source in sources.items():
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
    rec["warnings"] = list(sim.warnings)
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def evaluate(grasps: list[Grasp], out_dir, *, n_grasps: int = 100,
             config: EvalConfig | None = None, max_wall_s: float | None = None,
             log_every_s: float = 30.0) -> dict:
    """Run the evaluation (module docstring) into ``out_dir``; returns the results document.

    Grasps are visited in ``round_robin`` order until ``n_grasps`` have been evaluated (skipped
    ones do not count) or ``max_wall_s`` seconds passed (then it stops after the current grasp;
    rerun to resume). A results file of a different configuration raises ``ValueError``.
    """
    from tmd_torque.objects import load_object
    from tmd_torque.sim.torque_sources import get_torque_source

    cfg = config or EvalConfig()
    if n_grasps < 1:
        raise ValueError(f"n_grasps must be >= 1, got {n_grasps}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS_NAME
    if path.is_file():
        doc = load_results(path)
        if doc.get("config") != json.loads(json.dumps(cfg.to_dict())):
            raise ValueError(f"{path} was made with another configuration; use another --out")
    else:
        doc = {"format": RESULTS_FORMAT, "version": 1, "config": cfg.to_dict(), "grasps": {}}
    sources = {name: get_torque_source(name) for name in cfg.methods}
    objs: dict = {}
    t0 = t_log = time.monotonic()

    def n_done():
        return sum(1 for r in doc["grasps"].values() if not r.get("skipped"))

    for i in round_robin(grasps):
        if n_done() >= n_grasps:
            break
        if str(i) in doc["grasps"]:
            continue
        if max_wall_s is not None and time.monotonic() - t0 > max_wall_s:
            log.info("evaluate: wall-time budget of %.0f s used, stopping (rerun to resume)",
                     max_wall_s)
            break
        g = grasps[i]
        if g.object_spec not in objs:
            objs[g.object_spec] = load_object(g.object_spec)
        doc["grasps"][str(i)] = evaluate_grasp(g, objs[g.object_spec], i, cfg, sources)
        _atomic_json(path, doc)
        now = time.monotonic()
        if now - t_log > log_every_s:
            t_log = now
            log.info("evaluate: %d/%d grasps evaluated (%d visited), %.0f s", n_done(),
                     n_grasps, len(doc["grasps"]), now - t0)
    log.info("evaluate: %d grasps evaluated, %d skipped, %.0f s this run", n_done(),
             len(doc["grasps"]) - n_done(), time.monotonic() - t0)
    return doc


def _q(values, qs=(10, 25, 50, 75, 90)) -> dict:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {f"q{q}": None for q in qs}
    return {f"q{q}": float(np.percentile(v, q)) for q in qs}


def summary(doc: dict) -> dict:
    """Per method: F'_g - F_g quantiles (N), holds at F_g, deviation quantiles (mm, deg)."""
    recs = [r for r in doc["grasps"].values() if not r.get("skipped")]
    out = {"n_grasps": len(recs), "n_skipped": len(doc["grasps"]) - len(recs),
           "n_objects": len({r["object_spec"] for r in recs}), "methods": {}}
    for name in doc["config"]["methods"]:
        rows = [r["methods"][name] for r in recs if name in r.get("methods", {})]
        ok = [m for m in rows if "error" not in m]
        dev = [m["f_prime_minus_f_g_n"] for m in ok]
        hold = [m for m in ok if not m["broke_at_f_g"]]
        out["methods"][name] = {
            "n": len(ok), "n_error": len(rows) - len(ok),
            "f_prime_minus_f_g_n": _q(dev),
            "mean_abs_f_prime_minus_f_g_n": float(np.mean(np.abs(dev))) if dev else None,
            "frac_within_1n": float(np.mean(np.abs(dev) <= 1.0)) if dev else None,
            "frac_f_prime_ge_f_g": float(np.mean(np.array(dev) >= 0.0)) if dev else None,
            "frac_held_whole_interval": float(np.mean([m["held_whole_interval"] for m in ok]))
            if ok else None,
            "frac_hold_at_f_g": len(hold) / len(ok) if ok else None,
            "translation_mm": _q([m["translation_mm"] for m in hold], (50, 90)),
            "rotation_deg": _q([m["rotation_deg"] for m in hold], (50, 90)),
        }
    return out


def _density(ax, values, label, lo, hi):
    from scipy.stats import gaussian_kde

    v = np.asarray(values, dtype=float)
    x = np.linspace(lo, hi, 400)
    if v.size >= 2 and np.ptp(v) > 0:
        ax.plot(x, gaussian_kde(v)(x), label=f"{label} (n={v.size})")
    elif v.size:
        ax.axvline(v[0], label=f"{label} (n={v.size})")


def _save_fig(fig, path: Path) -> Path:
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=".png")


def plots(doc: dict, out_dir) -> list[Path]:
    """Fig. 5- and Fig. 7-like density plots (PNG, atomic) into ``out_dir``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    recs = [r for r in doc["grasps"].values() if not r.get("skipped")]
    extra = float(doc["config"]["extra_n"])
    methods = doc["config"]["methods"]

    def ok(name):
        return [r["methods"][name] for r in recs
                if name in r.get("methods", {}) and "error" not in r["methods"][name]]

    fig, ax = plt.subplots(figsize=(7, 4))
    for name in methods:
        _density(ax, [m["f_prime_minus_f_g_n"] for m in ok(name)], name, -extra - 2, extra + 2)
    ax.set_xlabel("F'_g - F_g (N); held the whole interval collected at +%g N" % extra)
    ax.set_ylabel("density")
    ax.set_title(f"Breaking-force deviation (paper Fig. 5), {len(recs)} grasps")
    ax.legend()
    fig.tight_layout()
    paths = [_save_fig(fig, out / "fig5_fprime_minus_fg.png")]
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name in methods:
        hold = [m for m in ok(name) if not m["broke_at_f_g"]]
        _density(axes[0], [m["translation_mm"] for m in hold], name, 0.0, 15.0)
        _density(axes[1], [m["rotation_deg"] for m in hold], name, 0.0, 15.0)
    axes[0].set_xlabel("translation (mm)")
    axes[1].set_xlabel("rotation (deg)")
    for a in axes:
        a.set_ylabel("density")
        a.legend()
    fig.suptitle("Object movement of grasps that hold at F_g (paper Fig. 7)")
    fig.tight_layout()
    paths.append(_save_fig(fig, out / "fig7_translation_rotation.png"))
    plt.close(fig)
    return paths
