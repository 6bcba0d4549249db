"""Simulated validation of the torques (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7) and grasp sets.

Evaluation (``evaluate``), per grasp i of the grasp set (round-robin over the objects):

1. Close the grasp in the MuJoCo protocol (``tmd_torque.sim.protocol.GraspSimulation.close``,
   object pose noise seed ``seed + i``).
2. F_g^max of the CLOSED grasp: ``tmd_torque.optimizer.fg_max`` (the elastic optimizer, per-link
   friction, gravity along -z of the object frame; generator ``default_rng([seed, i])``, no
   wall-time budget by default, so that it does not depend on the machine's load). Grasps with
   F_g^max < 0.1 N are skipped (recorded as skipped; the paper's U(0.1 N, ...) is empty).
3. F_g ~ U(0.1 N, min(20 N, F_g^max)) from ``default_rng([seed, i, 1])`` (paper Sec. IV-B).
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
   skips the grasps already in it (resumable) and adds sources a grasp lacks. Serial, or one
   Ray task per grasp (``workers`` / ``address``, ``tmd_torque.sim.eval_ray``). ``summary``
   gives the statistics per source, family and object (``summary_markdown``: the tables);
   ``plots`` writes ``fig5_fprime_minus_fg.png`` (densities of F'_g - F_g per source, like
   Fig. 5) and ``fig7_translation_rotation.png`` (densities of translation and rotation, q90
   dashed, like Fig. 7).

Grasp set (``grasp_set``): a fixed, deterministic set of sampled grasps
-------------------------------------------------------------------------
Objects: ``n_procedural`` specs from ``tmd_torque.objects.procedural_family(default_rng(seed))``
plus the YCB objects ``ycb``; per object k the grasp sampler (``tmd_torque.grasps.sampler``,
``n_candidates`` candidates, generator ``default_rng([seed, k])``) and only grasps with
``min_contacts``..``max_contacts`` contacts (``grasps.contacts``) are kept. Sampling costs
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


# --- the test-split grasp set -----------------------------------------------------------------
#: Version of the test-split grasp set's settings (a change regenerates cached files).
#: 2: sampled with the 0.25 mm contacts (``grasps.contacts.DEFAULT_THRESHOLD_M``, recorded as
#: ``contact_threshold_m``), 256 candidates as the dataset, no contact-count filter (the
#: sampler's F_g^max >= 0.5 N check is the filter; at 0.25 mm a grasp plans 3-5 contacts)
TEST_SET_VERSION = 2


def test_split_objects(n_procedural: int = 30, first_index: int | None = None) -> list:
    """The objects of the test-split grasp set: all of ``split.YCB_TEST`` and ``n_procedural``
    procedural objects of consecutive test-range indices from ``first_index`` (default: the
    start of the test range). ValueError for any index outside the test range."""
    from tmd_torque.data import split as sp

    lo, hi = sp.PROCEDURAL_RANGE["test"]
    first = lo if first_index is None else int(first_index)
    if n_procedural < 0 or not (lo <= first and first + n_procedural <= hi):
        raise ValueError(f"procedural test indices must lie in [{lo}, {hi}); got {n_procedural} "
                         f"from {first}")
    entries = [sp.ycb_entry(n) for n in sp.YCB_TEST]
    entries += [sp.procedural_entry(k) for k in range(first, first + n_procedural)]
    bad = [e.object_id for e in entries if e.split != "test"]
    if bad:  # never evaluate on training or validation objects
        raise ValueError(f"not test-split objects: {bad}")
    return entries


def sample_object_grasps(entry_dict: dict, settings: dict, k: int) -> dict:
    """Grasps of one test-split object (the k-th of the set): ``sample_grasps`` with
    ``default_rng([seed, crc32(object_id), 7, attempt])``, kept if ``min_contacts..max_contacts``
    contacts; while fewer than ``min_grasps_per_object`` are kept, again with 4x the candidates
    (up to ``max_candidates``; the last attempt's grasps count). Objects larger than the
    dataset's limit are skipped with the reason. Returns {"object_id", "grasps": [grasp dicts],
    "n_sampled", "n_candidates", "skipped", "wall_s"}."""
    from tmd_torque.data.labels import MAX_OBJECT_EXTENT_M, object_seed
    from tmd_torque.data.split import ObjectEntry
    from tmd_torque.grasps.sampler import sample_grasps
    from tmd_torque.objects import load_object

    t0 = time.perf_counter()
    e = ObjectEntry(**entry_dict)
    res = {"object_id": e.object_id, "grasps": [], "n_sampled": 0, "skipped": None}
    obj = load_object(e.spec)
    ext = float(np.max(obj.extents_m))
    if ext > MAX_OBJECT_EXTENT_M:
        res.update(skipped=f"largest extent {ext:.3f} m > {MAX_OBJECT_EXTENT_M} m",
                   wall_s=time.perf_counter() - t0)
        return res
    n_cand, attempt, oseed = int(settings["n_candidates"]), 0, object_seed(e.object_id)
    while True:
        rng = np.random.default_rng([settings["seed"], oseed, 7, attempt])
        grasps = sample_grasps(obj, rng, n_cand)
        kept = [g for g in grasps
                if settings["min_contacts"] <= g.meta["n_contacts"] <= settings["max_contacts"]]
        if len(kept) >= settings["min_grasps_per_object"] \
                or 4 * n_cand > settings["max_candidates"]:
            break
        # few grasps (small objects: most candidates lack a stand-off or an opposition):
        # a fresh stream with 4x the candidates
        n_cand, attempt = 4 * n_cand, attempt + 1
    for g in kept:
        g.meta.update(grasp_set=settings, object_index=k, object_id=e.object_id, split=e.split,
                      family=e.family, n_candidates_used=n_cand)
    res.update(grasps=[g.to_dict() for g in kept], n_sampled=len(grasps), n_candidates=n_cand,
               wall_s=time.perf_counter() - t0)
    return res


def grasp_set_test_split(path, *, n_procedural: int = 40, first_index: int | None = None,
                         seed: int = 0, n_candidates: int = 256, min_contacts: int = 1,
                         max_contacts: int = 40, min_grasps_per_object: int = 8,
                         max_candidates: int = 1536, regenerate: bool = False,
                         workers: int | None = None, address: str | None = None,
                         progress: bool = False) -> list[Grasp]:
    """The grasp set on test-split objects only (``test_split_objects``), cached in the grasp
    file ``path`` (regenerated when the recorded settings differ). Every grasp's meta has
    object_id, split ("test"), family, object_index and the settings (``grasp_set``).

    Sampling costs ~2-170 s per object (measured on 2 shared cores); ``workers`` /
    ``address`` run one Ray task per object (``tmd_torque.sim.eval_ray``). Objects finished
    so far are kept in ``<path>.partial.json`` so that an interrupted sampling resumes; it is
    removed when the set is complete.
    """
    from tmd_torque.grasps.format import grasp_from_dict

    if not (1 <= min_contacts <= max_contacts) or not (1 <= n_candidates <= max_candidates) \
            or min_grasps_per_object < 0:
        raise ValueError("need 1 <= min_contacts <= max_contacts, 1 <= n_candidates <= "
                         "max_candidates and min_grasps_per_object >= 0")
    entries = test_split_objects(n_procedural, first_index)
    path = Path(path)
    from tmd_torque.grasps.contacts import DEFAULT_THRESHOLD_M

    settings = {"kind": "test-split", "version": TEST_SET_VERSION, "seed": int(seed),
                "contact_threshold_m": DEFAULT_THRESHOLD_M,
                "objects": [e.object_id for e in entries], "n_candidates": int(n_candidates),
                "min_contacts": int(min_contacts), "max_contacts": int(max_contacts),
                "min_grasps_per_object": int(min_grasps_per_object),
                "max_candidates": int(max_candidates)}
    if path.is_file() and not regenerate:
        grasps = load_grasps(path)
        if grasps and all(g.meta.get("grasp_set") == settings for g in grasps):
            return grasps
        log.info("%s: recorded settings differ, regenerating", path)
    partial_path = path.with_name(path.name + ".partial.json")
    done: dict = {}
    if partial_path.is_file() and not regenerate:
        try:
            part = json.loads(partial_path.read_text(encoding="utf-8"))
            if part.get("settings") == settings:
                done = part["objects"]
        except (ValueError, KeyError) as exc:
            log.warning("%s unreadable (%s); sampling again", partial_path, exc)
    todo = [(e.to_dict(), settings, k) for k, e in enumerate(entries) if e.object_id not in done]
    path.parent.mkdir(parents=True, exist_ok=True)

    def on_result(res: dict) -> None:
        done[res["object_id"]] = res
        _atomic_json(partial_path, {"settings": settings, "objects": done})
        log.info("test grasp set: %s: %d of %d grasps kept (%d candidates)%s (%.0f s)",
                 res["object_id"], len(res["grasps"]), res["n_sampled"],
                 res.get("n_candidates", 0),
                 f", skipped: {res['skipped']}" if res["skipped"] else "", res["wall_s"])

    if todo:
        if workers is not None or address is not None:
            from tmd_torque.sim import eval_ray

            eval_ray.map_tasks(sample_object_grasps, todo, on_result, workers=workers,
                               address=address, progress=progress, desc="objects")
        else:
            for args in todo:
                on_result(sample_object_grasps(*args))
    out = [grasp_from_dict(d) for e in entries for d in done[e.object_id]["grasps"]]
    if not out:
        raise ValueError("the grasp sampler found no grasp on the test-split objects")
    save_grasps(path, out)
    partial_path.unlink(missing_ok=True)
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
    #: wall-time budget of F_g^max (s); None (default): none, so that a grasp's F_g^max and F_g
    #: do not depend on the machine's load (fg_max's own default is 5 s)
    fg_max_time_s: float | None = None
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
        if self.fg_max_time_s is not None and not self.fg_max_time_s > 0:
            raise ValueError("fg_max_time_s must be > 0 or None")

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


def object_fields(grasp: Grasp) -> dict:
    """object_id, split and family of a grasp: from its meta (``test_grasp_set``), else the
    spec (family = the spec's kind before ``:``, e.g. ``ycb``; object id = the spec)."""
    spec = grasp.object_spec
    return {"object_id": str(grasp.meta.get("object_id") or spec),
            "split": grasp.meta.get("split"),
            "family": str(grasp.meta.get("family") or spec.split(":", 1)[0].split(";", 1)[0])}


def evaluate_grasp(grasp: Grasp, obj, index: int, cfg: EvalConfig, sources: dict) -> dict:
    """Steps 1-4 of the module docstring for one grasp; returns its JSON record."""
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.optimizer.fg_max import fg_max
    from tmd_torque.sim.protocol import GraspSimulation, sweep_forces_n

    t0 = time.perf_counter()
    sim = GraspSimulation(grasp, obj, seed=cfg.seed + index, settings=cfg.settings)
    closed = sim.close()
    kin = getattr(sources.get("optimizer"), "kin", None)
    problem, g_dir = problem_from_grasp(closed.grasp_closed(), obj, kin)
    fm = fg_max(problem, g_dir, np.random.default_rng([cfg.seed, index]),
                max_solves=cfg.fg_max_solves, max_time_s=cfg.fg_max_time_s)
    rec = {"index": index, "object_spec": grasp.object_spec, **object_fields(grasp),
           "n_contacts": problem.n_contacts,
           "n_sim_contacts": len(closed.contacts), "f_g_max_n": fm.f_g_max_n
           if math.isfinite(fm.f_g_max_n) else None, "f_g_max_unbounded":
           bool(math.isinf(fm.f_g_max_n)), "closed": closed.summary()}
    if not fm.f_g_max_n >= cfg.f_g_min_n:
        rec.update(skipped=f"F_g^max = {fm.f_g_max_n:.3g} N < {cfg.f_g_min_n} N "
                           f"({fm.message or 'torque limits'})",
                   wall_time_s=time.perf_counter() - t0)
        return rec
    # a stream of its own: F_g does not depend on how many draws F_g^max's search made
    rng = np.random.default_rng([cfg.seed, index, 1])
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
        compute = getattr(source, "last_compute_s", None)  # the network's inference time
        if isinstance(compute, float) and math.isfinite(compute):
            rec["methods"][name]["compute_s"] = compute
    rec["warnings"] = list(sim.warnings)
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def _config_key(d: dict) -> dict:
    """A configuration for comparison: everything but the list of sources (sources can be
    added to an existing results file; each grasp record then gets the missing ones)."""
    d = json.loads(json.dumps(d))
    d.pop("methods", None)
    return d


def open_results(out_dir, cfg: EvalConfig) -> tuple[Path, dict]:
    """(path, document) of the results file in ``out_dir`` for ``cfg``: the existing one (its
    list of sources extended by ``cfg.methods``) or a new one. ValueError if the existing file
    was made with other settings (F_g, force grid, seed, simulation)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS_NAME
    if path.is_file():
        doc = load_results(path)
        if _config_key(doc.get("config", {})) != _config_key(cfg.to_dict()):
            raise ValueError(f"{path} was made with another configuration; use another --out")
        have = list(doc["config"].get("methods", []))
        doc["config"]["methods"] = have + [m for m in cfg.methods if m not in have]
    else:
        doc = {"format": RESULTS_FORMAT, "version": 1, "config": cfg.to_dict(), "grasps": {}}
    doc.setdefault("runs", [])
    return path, doc


def missing_methods(rec: dict | None, methods) -> tuple[str, ...] | None:
    """The sources of ``methods`` a grasp record still lacks (all of them for no record);
    None if nothing is to do (every source present, or the grasp was skipped)."""
    if rec is None:
        return tuple(methods)
    if rec.get("skipped"):
        return None
    miss = tuple(m for m in methods if m not in rec.get("methods", {}))
    return miss or None


def merge_record(old: dict | None, new: dict) -> dict:
    """A grasp record with the sources of ``new`` added to ``old`` (same grasp, same seeds:
    the closing, F_g^max and F_g are identical, so only the per-source parts are added)."""
    if old is None or old.get("skipped") or new.get("skipped"):
        return new
    out = dict(old)
    out["methods"] = {**old.get("methods", {}), **new.get("methods", {})}
    out["warnings"] = list(dict.fromkeys(old.get("warnings", []) + new.get("warnings", [])))
    out["wall_time_s"] = float(old.get("wall_time_s", 0.0)) + float(new.get("wall_time_s", 0.0))
    return out


def n_evaluated(doc: dict, methods) -> int:
    """Grasps of ``doc`` evaluated (not skipped) with every source in ``methods``."""
    return sum(1 for r in doc["grasps"].values()
               if not r.get("skipped") and missing_methods(r, methods) is None)


def check_sources(methods) -> dict:
    """One instance per source name (raises ValueError naming a source that cannot be built,
    e.g. ``network`` without shipped weights), before any grasp is run."""
    from tmd_torque.torques import get_torque_source

    return {name: get_torque_source(name) for name in methods}


def source_identity(source) -> str | None:
    """What makes a source's results reproducible beyond its name, or None: the network's
    weights hash and output scale (``NetworkTorques.identity``); None for the optimizer and
    the baselines, whose torques are fixed by the code."""
    ident = getattr(source, "identity", None)
    return None if ident is None else str(ident)


def refresh_changed_sources(doc: dict, sources: dict) -> list[str]:
    """Drop the per-grasp results of every source whose identity (``source_identity``) differs
    from the one recorded in ``doc["source_ids"]`` (or was never recorded), so that they are
    recomputed: a results file evaluated with older network weights must not be summarised as
    the new weights'. Records the current identities; returns the names dropped."""
    ids = doc.setdefault("source_ids", {})
    dropped = []
    for name, src in sources.items():
        cur = source_identity(src)
        if cur is None or ids.get(name) == cur:
            ids[name] = cur
            continue
        n = 0
        for rec in doc["grasps"].values():
            if name in rec.get("methods", {}):
                del rec["methods"][name]
                n += 1
        if n:
            log.warning("evaluate: %d results of %s were made by %s, not %s: recomputing them",
                        n, name, ids.get(name), cur)
            dropped.append(name)
        ids[name] = cur
    return dropped


def evaluate(grasps: list[Grasp], out_dir, *, n_grasps: int = 100,
             config: EvalConfig | None = None, max_wall_s: float | None = None,
             log_every_s: float = 30.0, workers: int | None = None, address: str | None = None,
             progress: bool = False) -> dict:
    """Run the evaluation (module docstring) into ``out_dir``; returns the results document.

    Grasps are visited in ``round_robin`` order until ``n_grasps`` have been evaluated (skipped
    ones do not count) or ``max_wall_s`` seconds passed (then it stops after the grasps under
    way; rerun to resume). A results file of a different configuration raises ``ValueError``;
    one of the same configuration with fewer sources gets the missing sources added per grasp.

    ``workers`` / ``address``: run the grasps as Ray tasks (``tmd_torque.sim.eval_ray``; a
    local instance with ``workers`` CPUs, or the cluster at ``address``); the driver writes
    each result into results.json as it arrives. Neither: serial, in this process. The results
    of a grasp do not depend on the engine (seeds are per grasp index). Every call appends
    ``{engine, workers, address, n_new, wall_s, ...}`` to ``doc["runs"]``.
    """
    cfg = config or EvalConfig()
    if n_grasps < 1:
        raise ValueError(f"n_grasps must be >= 1, got {n_grasps}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    path, doc = open_results(out_dir, cfg)
    sources = check_sources(cfg.methods)
    refresh_changed_sources(doc, sources)
    if workers is not None or address is not None:
        from tmd_torque.sim import eval_ray

        return eval_ray.evaluate_ray(grasps, path, doc, cfg, n_grasps=n_grasps,
                                     max_wall_s=max_wall_s, workers=workers, address=address,
                                     progress=progress)
    from tmd_torque.objects import load_object

    run = start_run(doc, "serial", 1, None)
    objs: dict = {}
    t0 = t_log = time.monotonic()
    bar = _progress_bar(progress, n_grasps, n_evaluated(doc, cfg.methods))
    try:
        for i in round_robin(grasps):
            if n_evaluated(doc, cfg.methods) >= n_grasps:
                break
            need = missing_methods(doc["grasps"].get(str(i)), cfg.methods)
            if need is None:
                continue
            if max_wall_s is not None and time.monotonic() - t0 > max_wall_s:
                log.info("evaluate: wall-time budget of %.0f s used, stopping (rerun to resume)",
                         max_wall_s)
                break
            g = grasps[i]
            if g.object_spec not in objs:
                objs[g.object_spec] = load_object(g.object_spec)
            rec = evaluate_grasp(g, objs[g.object_spec], i, cfg,
                                 {m: sources[m] for m in need})
            record_result(doc, path, i, rec, run, t0)
            if bar is not None and not rec.get("skipped"):
                bar.update(1)
            now = time.monotonic()
            if now - t_log > log_every_s:
                t_log = now
                log.info("evaluate: %d/%d grasps evaluated (%d visited), %.0f s",
                         n_evaluated(doc, cfg.methods), n_grasps, len(doc["grasps"]), now - t0)
    finally:
        if bar is not None:
            bar.close()
    finish_run(doc, path, run, t0)
    log.info("evaluate: %d grasps evaluated, %d skipped, %.0f s this run",
             n_evaluated(doc, cfg.methods), sum(1 for r in doc["grasps"].values()
                                                if r.get("skipped")), time.monotonic() - t0)
    return doc


def _progress_bar(progress: bool, total: int, initial: int):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=min(initial, total), unit="grasp", desc="evaluate",
                dynamic_ncols=True)


def start_run(doc: dict, engine: str, workers: int, address: str | None) -> dict:
    """Append this run's record to ``doc["runs"]`` (wall time updated with every write)."""
    run = {"engine": engine, "workers": int(workers), "address": address,
           "methods": list(doc["config"]["methods"]),
           "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "n_new": 0, "wall_s": 0.0, "finished": False}
    doc.setdefault("runs", []).append(run)
    return run


def record_result(doc: dict, path: Path, index: int, rec: dict, run: dict, t0: float) -> None:
    """Merge one grasp's record into the document and write results.json atomically."""
    key = str(index)
    doc["grasps"][key] = merge_record(doc["grasps"].get(key), rec)
    run["n_new"] += 1
    run["wall_s"] = time.monotonic() - t0
    _atomic_json(path, doc)


def finish_run(doc: dict, path: Path, run: dict, t0: float) -> None:
    run["wall_s"] = time.monotonic() - t0
    run["finished"] = True
    _atomic_json(path, doc)


# --- summary ----------------------------------------------------------------------------------
def _q(values, qs=(10, 25, 50, 75, 90)) -> dict:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {f"q{q}": None for q in qs}
    return {f"q{q}": float(np.percentile(v, q)) for q in qs}


def source_stats(rows: list[dict]) -> dict:
    """The statistics of one torque source over its per-grasp records ``rows``."""
    ok = [m for m in rows if "error" not in m]
    dev = np.array([m["f_prime_minus_f_g_n"] for m in ok], dtype=float)
    hold = [m for m in ok if not m["broke_at_f_g"]]
    tau = [float(np.mean(np.abs(m["tau_nm"]))) for m in ok]
    return {
        "n": len(ok), "n_error": len(rows) - len(ok),
        "frac_hold_at_f_g": len(hold) / len(ok) if ok else None,
        # errors (e.g. the optimizer finds no torques) counted as not holding
        "frac_hold_at_f_g_incl_errors": len(hold) / len(rows) if rows else None,
        "f_prime_minus_f_g_n": _q(dev),
        "mean_abs_f_prime_minus_f_g_n": float(np.mean(np.abs(dev))) if dev.size else None,
        "frac_within_1n": float(np.mean(np.abs(dev) <= 1.0)) if dev.size else None,
        "frac_f_prime_ge_f_g": float(np.mean(dev >= 0.0)) if dev.size else None,
        "frac_held_whole_interval": float(np.mean([m["held_whole_interval"] for m in ok]))
        if ok else None,
        "translation_mm": _q([m["translation_mm"] for m in hold], (50, 90)),
        "rotation_deg": _q([m["rotation_deg"] for m in hold], (50, 90)),
        "mean_abs_tau_nm": float(np.mean(tau)) if tau else None,
        # inference time of sources that report it (the network), s
        "compute_s": _q([m["compute_s"] for m in ok if "compute_s" in m], (50, 99)),
    }


def _evaluated(doc: dict) -> list[dict]:
    return [r for r in doc["grasps"].values() if not r.get("skipped")]


def _family_of(rec: dict) -> str:
    return rec.get("family") or rec["object_spec"].split(":", 1)[0].split(";", 1)[0]


def _object_of(rec: dict) -> str:
    return rec.get("object_id") or rec["object_spec"]


def sources_present(doc: dict) -> list[str]:
    """The sources with at least one record in ``doc``, in the configuration's order."""
    recs = _evaluated(doc)
    return [m for m in doc["config"]["methods"] if any(m in r.get("methods", {}) for r in recs)]


def _group_stats(recs: list[dict], methods) -> dict:
    return {name: source_stats([r["methods"][name] for r in recs
                                if name in r.get("methods", {})]) for name in methods}


def summary(doc: dict) -> dict:
    """Per source (``methods``): holding at F_g, F'_g - F_g quantiles (N) and share within
    +-1 N, movement q50/q90 (mm, deg) over the grasps that hold at F_g, mean |tau| (N m);
    the same per object family (``by_family``) and per object (``by_object``)."""
    recs = _evaluated(doc)
    methods = list(doc["config"]["methods"])
    out = {"n_grasps": len(recs), "n_skipped": len(doc["grasps"]) - len(recs),
           "n_objects": len({_object_of(r) for r in recs}), "methods": _group_stats(recs, methods),
           "by_family": {}, "by_object": {}}
    fams: dict[str, list] = collections.defaultdict(list)
    objs: dict[str, list] = collections.defaultdict(list)
    for r in recs:
        fams[_family_of(r)].append(r)
        objs[_object_of(r)].append(r)
    for fam in sorted(fams):
        rs = fams[fam]
        out["by_family"][fam] = {"n_grasps": len(rs), "n_objects": len({_object_of(r) for r in rs}),
                                 "methods": _group_stats(rs, methods)}
    for oid in sorted(objs):
        rs = objs[oid]
        out["by_object"][oid] = {"family": _family_of(rs[0]), "object_spec": rs[0]["object_spec"],
                                 "n_grasps": len(rs), "methods": _group_stats(rs, methods)}
    runs = doc.get("runs", [])
    out["runs"] = [{k: r.get(k) for k in ("engine", "workers", "n_new", "wall_s", "finished")}
                   for r in runs]
    return out


def _fmt(v, nd=2, pct=False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f} %" if pct else f"{v:.{nd}f}"


_MD_HEAD = ("| n | hold at F_g | F'-F within +-1 N | F'-F q10 / q50 / q90 (N) | "
            "transl. q50 / q90 (mm) | rot. q50 / q90 (deg) | mean abs tau (N m) |")


def _md_row(m: dict) -> str:
    d, t, r = m["f_prime_minus_f_g_n"], m["translation_mm"], m["rotation_deg"]
    n = f"{m['n']}" + (f" (+{m['n_error']} err)" if m["n_error"] else "")
    return (f"| {n} | {_fmt(m['frac_hold_at_f_g'], pct=True)} | "
            f"{_fmt(m['frac_within_1n'], pct=True)} | "
            f"{_fmt(d['q10'], 1)} / {_fmt(d['q50'], 1)} / {_fmt(d['q90'], 1)} | "
            f"{_fmt(t['q50'])} / {_fmt(t['q90'])} | {_fmt(r['q50'])} / {_fmt(r['q90'])} | "
            f"{_fmt(m['mean_abs_tau_nm'], 3)} |")


#: F_g bins (N) of ``by_load``: light loads finely, where the +-1 N share is won or lost
LOAD_EDGES_N = (0.0, 1.0, 2.0, 4.0, 7.0, 10.0, 20.0)


def by_load(doc: dict, edges=LOAD_EDGES_N) -> list[dict]:
    """``source_stats`` of every source over the evaluated grasps with F_g in [lo, hi) per bin
    of ``edges`` (N; the last bin includes its upper edge)."""
    recs, methods = _evaluated(doc), sources_present(doc)
    out = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = k == len(edges) - 2
        sel = [r for r in recs if lo <= r["f_g_n"] < hi or (last and r["f_g_n"] == hi)]
        out.append({"f_g_lo_n": lo, "f_g_hi_n": hi, "n_grasps": len(sel),
                    "sources": _group_stats(sel, methods)})
    return out


def by_load_markdown(doc: dict, edges=LOAD_EDGES_N) -> str:
    """One row per F_g bin, one column per source: share within +-1 N / share holding at F_g /
    rotation q90 (deg) over the holding grasps."""
    rows = by_load(doc, edges)
    methods = list(rows[0]["sources"]) if rows else sources_present(doc)
    lines = ["| F_g (N) | grasps | " + " | ".join(methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    for b in rows:
        cells = []
        for m in methods:
            st = b["sources"][m]
            if not st["n"]:
                cells.append("-")
                continue
            rot = st["rotation_deg"]["q90"]
            cells.append(f"{100 * st['frac_within_1n']:.0f} % / {100 * st['frac_hold_at_f_g']:.0f}"
                         f" % / {'-' if rot is None else f'{rot:.1f}'}")
        lines.append(f"| {b['f_g_lo_n']:g}-{b['f_g_hi_n']:g} | {b['n_grasps']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class GoalMetric:
    """One goal number of ``bootstrap``: its ``source_stats`` entry, its table label, and
    whether larger is better (the shares) or smaller (the movement q90s)."""

    key: str
    sub: str | None
    label: str
    share: bool

    def of(self, st: dict):
        return st[self.key] if self.sub is None else st[self.key][self.sub]


BOOTSTRAP_METRICS = {
    "hold": GoalMetric("frac_hold_at_f_g", None, "hold at F_g (%)", True),
    "within_1n": GoalMetric("frac_within_1n", None, "within +-1 N (%)", True),
    "transl_q90_mm": GoalMetric("translation_mm", "q90", "transl. q90 (mm)", False),
    "rot_q90_deg": GoalMetric("rotation_deg", "q90", "rot. q90 (deg)", False)}


def bootstrap(doc: dict, *, n_boot: int = 2000, seed: int = 0, level: float = 0.9,
              reference: str | None = "baseline-scaled") -> dict:
    """How sure the goal numbers are: an object-cluster bootstrap of the evaluation.

    The grasps of one object are not independent (same shape, often similar grasps), so a
    replicate draws the n_obj OBJECTS with replacement (``default_rng(seed).integers(0, n_obj,
    (n_boot, n_obj))``, objects in sorted order) and takes all their grasps; every metric of
    ``BOOTSTRAP_METRICS`` is then ``source_stats`` of that multiset, for every source on the
    same replicate (paired: the sources ran the same grasps). Per source and metric: the point
    estimate (all grasps, = ``summary``), the central ``level`` interval of the replicates, and,
    for the sources other than ``reference``, the same for the difference source - reference
    with the share of replicates in which the source is better (larger for the shares, smaller
    for the movement q90s)."""
    if not 0.0 < level < 1.0 or n_boot < 1:
        raise ValueError("need 0 < level < 1 and n_boot >= 1")
    recs, methods = _evaluated(doc), sources_present(doc)
    if reference is not None and reference not in methods:
        reference = None
    objs = sorted({_object_of(r) for r in recs})
    by_obj = collections.defaultdict(list)
    for r in recs:
        by_obj[_object_of(r)].append(r)
    draws = np.random.default_rng(seed).integers(0, len(objs), (n_boot, len(objs)))

    def stats_of(sel):
        return {m: {k: g.of(st) for k, g in BOOTSTRAP_METRICS.items()}
                for m, st in _group_stats(sel, methods).items()}

    point = stats_of(recs)
    reps = [stats_of([r for j in row for r in by_obj[objs[j]]]) for row in draws]
    lo_q, hi_q = 100 * (1 - level) / 2, 100 * (1 + level) / 2

    def interval(vals):
        v = np.array([np.nan if x is None else x for x in vals], dtype=float)
        v = v[np.isfinite(v)]
        return [float(np.percentile(v, lo_q)), float(np.percentile(v, hi_q))] if v.size else None

    out = {"n_boot": n_boot, "seed": seed, "level": level, "n_objects": len(objs),
           "n_grasps": len(recs), "reference": reference, "sources": {}}
    for m in methods:
        row = {}
        for k in BOOTSTRAP_METRICS:
            row[k] = {"point": point[m][k], "interval": interval([r[m][k] for r in reps])}
            if reference is not None and m != reference:
                d = [None if r[m][k] is None or r[reference][k] is None
                     else r[m][k] - r[reference][k] for r in reps]
                dv = np.array([x for x in d if x is not None], dtype=float)
                sign = 1.0 if BOOTSTRAP_METRICS[k].share else -1.0
                row[k]["minus_reference"] = {
                    "point": None if point[m][k] is None or point[reference][k] is None
                    else point[m][k] - point[reference][k],
                    "interval": interval(d),
                    "p_better": float(np.mean(sign * dv > 0)) if dv.size else None}
        out["sources"][m] = row
    return out


def bootstrap_markdown(b: dict) -> str:
    """A table of ``bootstrap``: per source and metric the point and its interval, and the
    difference to the reference with the share of replicates in which the source is better."""
    def f(k, v):
        return "-" if v is None else (f"{100 * v:.1f}" if BOOTSTRAP_METRICS[k].share
                                      else f"{v:.2f}")

    names = {k: g.label for k, g in BOOTSTRAP_METRICS.items()}
    lines = [f"Object-cluster bootstrap: {b['n_boot']} replicates of the {b['n_objects']} objects "
             f"({b['n_grasps']} grasps), central {100 * b['level']:.0f} % intervals"
             + (f"; difference to {b['reference']} with the share of replicates in which the "
                "source is better" if b["reference"] else "") + ".", "",
             "| source | " + " | ".join(names.values()) + " |", "|---|" + "---|" * len(names)]
    for m, row in b["sources"].items():
        cells = []
        for k in names:
            c = row[k]
            iv = c["interval"]
            lo, hi = (f(k, iv[0]), f(k, iv[1])) if iv else ("-", "-")
            cell = f"{f(k, c['point'])} [{lo}, {hi}]"
            d = c.get("minus_reference")
            if d is not None and d["point"] is not None:
                cell += f"; {'+' if d['point'] >= 0 else ''}{f(k, d['point'])}, better in " \
                        f"{100 * d['p_better']:.0f} %"
            cells.append(cell)
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_markdown(doc_or_summary: dict, *, per_object: bool = True) -> str:
    """Markdown tables of ``summary``: all grasps per source, per family x source and (with
    ``per_object``) per object x source. Accepts a results document or its summary."""
    s = summary(doc_or_summary) if "grasps" in doc_or_summary else doc_or_summary
    methods = [m for m, st in s["methods"].items() if st["n"] or st["n_error"]]
    sep = "|" + "---|" * (_MD_HEAD.count("|") - 1)
    lines = [f"{s['n_grasps']} grasps on {s['n_objects']} objects ({s['n_skipped']} skipped: "
             "F_g^max < 0.1 N). Movement over the grasps that hold at F_g; errors: the source "
             "gave no torques (counted in n, not in the shares).", "",
             "| source " + _MD_HEAD, "|---" + sep]
    lines += [f"| {m} " + _md_row(s["methods"][m]) for m in methods]
    groups = [("family", s["by_family"])] + ([("object", s["by_object"])] if per_object else [])
    for label, table in groups:
        lines += ["", f"Per {label}:", "", f"| {label} | source " + _MD_HEAD, "|---|---" + sep]
        for key, g in table.items():
            for m in methods:
                st = g["methods"].get(m)
                if st and (st["n"] or st["n_error"]):
                    lines.append(f"| {key} | {m} " + _md_row(st))
    return "\n".join(lines) + "\n"


# --- plots ------------------------------------------------------------------------------------
def _density(ax, values, label, lo, hi):
    """Kernel density of ``values`` on [lo, hi] (a vertical line for < 2 distinct values);
    returns the line's colour."""
    from scipy.stats import gaussian_kde

    v = np.asarray(values, dtype=float)
    x = np.linspace(lo, hi, 400)
    if v.size >= 2 and np.ptp(v) > 0:
        (line,) = ax.plot(x, gaussian_kde(v)(x), label=f"{label} (n={v.size})")
        return line.get_color()
    if v.size:
        return ax.axvline(v[0], label=f"{label} (n={v.size})").get_color()
    return None


def _new_figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save_fig(fig, path: Path) -> Path:
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=".png")


def plots(doc: dict, out_dir) -> list[Path]:
    """Fig. 5- and Fig. 7-like density plots (PNG, atomic) of every source present in the
    results into ``out_dir``; their paths. Fig. 7 marks each source's q90 with a dashed line."""
    out = Path(out_dir)
    recs = _evaluated(doc)
    extra = float(doc["config"]["extra_n"])
    methods = sources_present(doc)

    def ok(name):
        return [r["methods"][name] for r in recs
                if name in r.get("methods", {}) and "error" not in r["methods"][name]]

    fig = _new_figure((7, 4))
    ax = fig.add_subplot(1, 1, 1)
    for name in methods:
        _density(ax, [m["f_prime_minus_f_g_n"] for m in ok(name)], name, -extra - 2, extra + 2)
    ax.set_xlabel("F'_g - F_g (N); held the whole interval collected at +%g N" % extra)
    ax.set_ylabel("density")
    ax.set_title(f"Breaking-force deviation (paper Fig. 5), {len(recs)} grasps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths = [_save_fig(fig, out / "fig5_fprime_minus_fg.png")]
    fig = _new_figure((11, 4))
    axes = [fig.add_subplot(1, 2, k) for k in (1, 2)]
    for name in methods:
        hold = [m for m in ok(name) if not m["broke_at_f_g"]]
        for ax, key, hi in ((axes[0], "translation_mm", 15.0), (axes[1], "rotation_deg", 15.0)):
            v = [m[key] for m in hold]
            colour = _density(ax, v, name, 0.0, hi)
            if v:
                ax.axvline(float(np.percentile(v, 90)), color=colour, linestyle="--", lw=1)
    axes[0].set_xlabel("translation (mm); dashed: q90")
    axes[1].set_xlabel("rotation (deg); dashed: q90")
    for a in axes:
        a.set_ylabel("density")
        a.legend(fontsize=8)
    fig.suptitle("Object movement of grasps that hold at F_g (paper Fig. 7)")
    fig.tight_layout()
    paths.append(_save_fig(fig, out / "fig7_translation_rotation.png"))
    return paths
