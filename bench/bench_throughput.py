"""Label generator throughput, today's path vs the new one, in one process (issue 22).

For each object (``split.procedural_entry`` indices, by default one per procedural family)
``labels.label_object`` runs twice with the default ``LabelConfig`` (seed 0, 256 candidates,
4 labels per grasp), in alternating order (A B, B A, ...):

* ``base``: today's path, i.e. the package without the throughput changes: every kept grasp
  closed again by the label step (``reuse_closings=False``), and the sampler's proposal
  closing and the protocol's contact selection as they were (``BASELINE``: verbatim copies of
  ``ClosingScene.close``, ``ClosingScene.finger_forces_n`` and
  ``GraspSimulation._hand_object_contacts`` of commit d4124d0, patched in for that run only;
  everything else is the package's own code on both paths);
* ``new``: the package as it is.

Measured is CPU time (``time.process_time`` of this single-threaded process, so the other
jobs on the machine change it little), per object and per stage:

    proposal   the sampler's candidates (approach, proposal closing, contacts, epsilon score)
    check      the sampler's holding checks (``protocol_check``): closing + F_g^max
    closing    the label step's protocol closings (0 where the check's closing is reused)
    fg_max     the label step's F_g^max
    optimizer  the label step's torque solves        sim_verdict  the hold phases
    other      the rest (loading, grouping, arrays)

``base`` also runs without ``optimizer.solver.solve_memo`` (``label_object``'s
``reuse_solves=False``), ``new`` with it.

With ``--options`` three more paths run the new path with the off-by-default options that
change labels: ``opt`` (``LabelConfig.unit_from_fg_max``), ``cert``
(``LabelConfig.solver_certify_rtol`` = ``--certify-rtol``, 1e-3 by default) and ``cert_unit``
(both); their labels are compared with ``base``'s where the grasps are the same (statuses,
held verdicts, F_g, torques, torques per newton of load, F_g^max).

Printed: labelled grasps (grasps with >= 1 label) per CPU second of each path, the ratio, the
stage split, and whether the two label sets are identical (SHA-256 over every array of each
object's shard, the summary's CPU times dropped); exit 1 if they are not. The projection to
the 2-core machine: 2 workers x labelled grasps per CPU-s (the generator's tasks are
single-threaded and independent; Ray's start-up and the load imbalance of a short run are not
in it).

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_throughput.py [--objects 0,2,3,4,5,7,8,11,12]
        [--candidates 256] [--options] [--certify-rtol 1e-3] [--json out/bench_throughput.json]
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import logging
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

#: LabelConfig.solver_certify_rtol of the cert paths (``--certify-rtol``)
CERTIFY_RTOL = [1e-3]
STAGES = ("proposal", "check", "closing", "fg_max", "optimizer", "sim_verdict", "other")
DEFAULT_OBJECTS = (0, 2, 3, 4, 5, 7, 8, 11, 12)  # cylinder hull sphere box superquadric can
#                                                  ellipsoid cup bottle


# --- today's path (commit d4124d0), verbatim ----------------------------------------------------
def _base_finger_forces_n(self) -> tuple[np.ndarray, np.ndarray]:
    m, d = self.model, self.data
    f_obj = np.zeros(len(self.hand.fingers))
    f_table = np.zeros(len(self.hand.fingers))
    n = d.ncon
    if n == 0:
        return f_obj, f_table
    g = d.contact.geom[:n]
    fo = self._finger_of_geom[g]                   # (n, 2)
    first = fo[:, 0] != -2                         # the hand geom is geom1
    finger = np.where(first, fo[:, 0], fo[:, 1])
    other = np.where(first, g[:, 1], g[:, 0])
    table = other == self.table_geom
    use = (finger >= 0) & (table | self._is_object_geom[other])
    for i in np.flatnonzero(use):
        mujoco.mj_contactForce(m, d, int(i), self._force)
        (f_table if table[i] else f_obj)[finger[i]] += abs(self._force[0])
    return f_obj, f_table


def _base_close(self, q0_12, closed_12=None):
    from tmd_torque.hand.description import FINGER_NAMES, Q_MAX_RAD, Q_MIN_RAD

    cfg, m, d = self.cfg, self.model, self.data
    dt = m.opt.timestep
    n_close = max(1, int(round(cfg.close_time_s / dt)))
    n_settle = max(1, int(round(cfg.settle_time_s / dt)))
    target = q0_12.copy()
    if closed_12 is None:
        closed = q0_12.copy()
        for fi in range(len(FINGER_NAMES)):
            closed[3 * fi + 1] = cfg.close_j1_rad
            closed[3 * fi + 2] = cfg.close_j2_rad
        closed = np.clip(closed, Q_MIN_RAD, Q_MAX_RAD)
    else:
        closed = np.asarray(closed_12, dtype=float)
    stopped = np.zeros(len(FINGER_NAMES), dtype=bool)
    d.ctrl[self.act_id] = q0_12
    on_table = np.zeros(len(FINGER_NAMES), dtype=bool)
    for k in range(n_close + n_settle):
        s = min(1.0, (k + 1) / n_close)
        ramp = q0_12 + s * (closed - q0_12)
        for fi in range(len(FINGER_NAMES)):
            if not stopped[fi]:
                target[3 * fi: 3 * fi + 3] = ramp[3 * fi: 3 * fi + 3]
        d.ctrl[self.act_id] = target
        mujoco.mj_step(m, d)
        f_obj, f_table = _base_finger_forces_n(self)
        for fi in np.flatnonzero(~stopped & ((f_obj > cfg.stop_force_n)
                                             | (f_table > cfg.stop_force_n))):
            stopped[fi] = True
            on_table[fi] = f_table[fi] > cfg.stop_force_n
            sl = slice(3 * fi + 1, 3 * fi + 3)
            target[sl] = d.qpos[self.act_qadr[sl]] + cfg.hold_torque_nm / cfg.kp_nm_per_rad
    q12 = np.clip(d.qpos[self.act_qadr].copy(), Q_MIN_RAD, Q_MAX_RAD)
    return q12, on_table


def _base_hand_object_contacts(self):
    n = self.data.ncon
    if n == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    g = self.data.contact.geom[:n]
    is_obj = np.isin(g, self.scene.object_geom_ids)
    hand = self.scene.hand_geom_mask[g]
    sel1 = is_obj[:, 0] & hand[:, 1]
    sel2 = is_obj[:, 1] & hand[:, 0]
    idx = np.flatnonzero(sel1 | sel2)
    hand_geom = np.where(sel1[idx], g[idx, 1], g[idx, 0])
    return idx, hand_geom


BASELINE = {("tmd_torque.grasps.sampler", "ClosingScene", "close"): _base_close,
            ("tmd_torque.grasps.sampler", "ClosingScene", "finger_forces_n"):
                _base_finger_forces_n,
            ("tmd_torque.sim.protocol", "GraspSimulation", "_hand_object_contacts"):
                _base_hand_object_contacts}


@contextlib.contextmanager
def patched(items: dict):
    """Set ``module.Class.attr`` (or ``module.attr`` with Class None) to the given values for
    the duration of the block, restoring them afterwards."""
    import importlib

    saved = []
    try:
        for (mod, cls, attr), value in items.items():
            owner = importlib.import_module(mod)
            if cls is not None:
                owner = getattr(owner, cls)
            saved.append((owner, attr, owner.__dict__[attr] if cls else getattr(owner, attr)))
            setattr(owner, attr, value)
        yield
    finally:
        for owner, attr, value in reversed(saved):
            setattr(owner, attr, value)


# --- stage timing -------------------------------------------------------------------------------
class StageClock:
    """CPU time of the sampler's stages and of the label step's closings / F_g^max, by
    wrapping the functions the package calls by module attribute (``patched``)."""

    def __init__(self):
        import tmd_torque.grasps.sampler as sampler
        import tmd_torque.optimizer.fg_max as fgm
        import tmd_torque.sim.protocol as protocol

        self.t = dict.fromkeys(("proposal", "check", "closing", "fg_max"), 0.0)
        self.in_check = False
        clock = self
        cand, check = sampler.sample_candidates, sampler.protocol_check
        close, fg = protocol.GraspSimulation.close, fgm.fg_max

        def sample_candidates(*a, **k):
            c0 = time.process_time()
            try:
                return cand(*a, **k)
            finally:
                clock.t["proposal"] += time.process_time() - c0

        def protocol_check(*a, **k):
            c0 = time.process_time()
            clock.in_check = True
            try:
                return check(*a, **k)
            finally:
                clock.in_check = False
                clock.t["check"] += time.process_time() - c0

        def sim_close(sim):
            c0 = time.process_time()
            try:
                return close(sim)
            finally:
                if not clock.in_check:
                    clock.t["closing"] += time.process_time() - c0

        def fg_max(*a, **k):
            c0 = time.process_time()
            try:
                return fg(*a, **k)
            finally:
                if not clock.in_check:
                    clock.t["fg_max"] += time.process_time() - c0

        self.patches = {("tmd_torque.grasps.sampler", None, "sample_candidates"): sample_candidates,
                        ("tmd_torque.grasps.sampler", None, "protocol_check"): protocol_check,
                        ("tmd_torque.sim.protocol", "GraspSimulation", "close"): sim_close,
                        ("tmd_torque.optimizer.fg_max", None, "fg_max"): fg_max}


def shard_digest(arrays: dict) -> str:
    """SHA-256 over every array of a shard (name, dtype, shape, bytes); the summary's JSON
    without its CPU times."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        v = np.asarray(arrays[k])
        if k == "summary_json":
            d = json.loads(str(v))
            d.pop("times", None)
            v = np.array(json.dumps(d, sort_keys=True))
        h.update(k.encode() + v.dtype.str.encode() + str(v.shape).encode() + v.tobytes())
    return h.hexdigest()


def run_one(entry, cfg, path: str) -> dict:
    from dataclasses import replace

    from tmd_torque.data.labels import label_object

    clock = StageClock()
    patches = dict(clock.patches)
    if path == "base":
        patches.update(BASELINE)
    if path == "opt":
        cfg = replace(cfg, unit_from_fg_max=True)
    if path.startswith("cert"):
        cfg = replace(cfg, solver_certify_rtol=CERTIFY_RTOL[0],
                      unit_from_fg_max=path == "cert_unit")
    with patched(patches):
        c0 = time.process_time()
        arrays, summary = label_object(entry, cfg, reuse_closings=(path != "base"),
                                       reuse_solves=(path != "base"))
        cpu = time.process_time() - c0
    st = dict(clock.t)
    st["optimizer"] = float(summary["times"]["optimizer_s"])
    st["sim_verdict"] = float(summary["times"]["sim_verdict_s"])
    st["other"] = cpu - sum(st.values())
    return {"cpu_s": cpu, "stages_s": st, "n_grasps": summary["n_grasps"],
            "labelled": len(set(arrays["label_grasp"].tolist())),
            "n_labels": summary["n_labels"], "sha256": shard_digest(arrays),
            "labels": {k: arrays[k] for k in ("label_grasp", "status", "tau_nm", "held",
                                              "f_g_n", "f_g_max_n", "q_closed_rad",
                                              "p_hand_object_m")}}


def compare_labels(a: dict, b: dict) -> dict:
    """How the labels of two runs of one object differ, where both have the same grasps (their
    closed states ``q_closed_rad``, ``p_hand_object_m`` bit for bit) and label rows
    (``label_grasp``): counts, equal statuses, equal held
    verdicts, equal F_g, max |tau_a - tau_b| / max(|tau_a|, 1e-3 N m) over the labels optimal
    in both (``tau_rel_diff``), the same for the torques per newton of load, tau / F_g
    (``unit_tau_rel_diff``: the comparison that stays meaningful where F_g^max and so the
    drawn F_g moved), and |F_g^max_b / F_g^max_a - 1| per grasp."""
    same = all(a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes()
               for k in ("q_closed_rad", "p_hand_object_m"))
    if not same or a["label_grasp"].tolist() != b["label_grasp"].tolist():
        return {"comparable": False, "labels": len(a["status"]), "labels_b": len(b["status"])}
    both = (a["status"] == "optimal") & (b["status"] == "optimal")
    ta, tb = a["tau_nm"][both], b["tau_nm"][both]
    d = np.abs(ta - tb).max(axis=1, initial=0.0)
    scale = np.maximum(np.abs(ta).max(axis=1, initial=0.0), 1e-3)
    ua, ub = ta / a["f_g_n"][both, None], tb / b["f_g_n"][both, None]
    du = np.abs(ua - ub).max(axis=1, initial=0.0)
    su = np.maximum(np.abs(ua).max(axis=1, initial=0.0), 1e-3)
    fa, fb = a["f_g_max_n"], b["f_g_max_n"]
    ok = np.isfinite(fa) & np.isfinite(fb) & (fa > 0)
    return {"comparable": True, "labels": len(a["status"]),
            "same_status": int((a["status"] == b["status"]).sum()),
            "same_held": int((a["held"] == b["held"]).sum()),
            "same_f_g": int((a["f_g_n"] == b["f_g_n"]).sum()),
            "tau_identical": int((d == 0).sum()), "optimal_both": int(both.sum()),
            "tau_rel_diff": [float(x) for x in d / scale],
            "unit_tau_rel_diff": [float(x) for x in du / su],
            "fg_max_rel_diff": [float(x) for x in np.abs(fb[ok] / fa[ok] - 1.0)]}


def summarise_comparison(c: list[dict]) -> dict:
    """The totals of ``compare_labels`` over objects (quantiles q50 / q90 / max)."""
    ok = [x for x in c if x["comparable"]]

    def q(key):
        v = np.concatenate([np.asarray(x[key], float) for x in ok] + [np.zeros(0)])
        return [float(t) for t in np.percentile(v, [50, 90, 100])] if len(v) else [np.nan] * 3

    return {"objects": len(c), "objects_comparable": len(ok),
            "labels": sum(x["labels"] for x in ok),
            "labels_not_comparable_a_b": [sum(x["labels"] for x in c if not x["comparable"]),
                                          sum(x["labels_b"] for x in c if not x["comparable"])],
            **{k: sum(x[k] for x in ok) for k in ("same_status", "same_held", "same_f_g",
                                                  "optimal_both", "tau_identical")},
            "tau_rel_diff_q50_q90_max": q("tau_rel_diff"),
            "unit_tau_rel_diff_q50_q90_max": q("unit_tau_rel_diff"),
            "fg_max_rel_diff_q50_q90_max": q("fg_max_rel_diff")}


def comparison_text(name: str, o: dict) -> str:
    a, b, c = o["tau_rel_diff_q50_q90_max"], o["unit_tau_rel_diff_q50_q90_max"], \
        o["fg_max_rel_diff_q50_q90_max"]
    nc = o["labels_not_comparable_a_b"]
    return (f"{name} / base: labels of {o['objects_comparable']} of {o['objects']} objects "
            f"comparable (same grasps; the others {nc[0]} base / {nc[1]} labels): "
            f"{o['same_status']} / {o['labels']} same status, {o['same_held']} same held "
            f"verdict, {o['same_f_g']} same F_g, torques identical on {o['tau_identical']} / "
            f"{o['optimal_both']}; relative max |d tau| q50 / q90 / max {a[0]:.2e} / {a[1]:.2e}"
            f" / {a[2]:.2e}, per newton of load {b[0]:.2e} / {b[1]:.2e} / {b[2]:.2e}; "
            f"|d F_g^max| / F_g^max {c[0]:.2e} / {c[1]:.2e} / {c[2]:.2e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=",".join(map(str, DEFAULT_OBJECTS)),
                    help="procedural object indices (split.procedural_entry), comma-separated")
    ap.add_argument("--candidates", type=int, default=None,
                    help="sampler candidates (default: LabelConfig's)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--options", action="store_true",
                    help="also run the new path with the off-by-default options that change "
                         "labels (LabelConfig.unit_from_fg_max: opt; solver_certify_rtol: "
                         "cert; both: cert_unit) and compare their labels with base's")
    ap.add_argument("--certify-rtol", type=float, default=1e-3,
                    help="LabelConfig.solver_certify_rtol of the cert paths (default 1e-3)")
    args = ap.parse_args(argv)
    try:
        idx = [int(x) for x in args.objects.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--objects must be integers separated by commas, got {args.objects!r}")
    if not idx or min(idx) < 0:
        ap.error("--objects needs at least one index >= 0")
    logging.getLogger("tmd_torque").setLevel(logging.ERROR)
    from tmd_torque.data import split
    from tmd_torque.data.labels import LabelConfig, label_object

    cfg = LabelConfig(seed=0) if args.candidates is None else LabelConfig(
        seed=0, n_candidates=args.candidates)
    # warm-up: numba's kernels (loaded or compiled once per process) and imports
    label_object(split.procedural_entry(idx[0]), LabelConfig(seed=0, n_candidates=8))
    CERTIFY_RTOL[0] = args.certify_rtol
    rows = []
    options = ("opt", "cert", "cert_unit") if args.options else ()
    paths = ("base", "new") + options
    for n, k in enumerate(idx):
        entry = split.procedural_entry(k)
        order = ("base", "new") if n % 2 == 0 else ("new", "base")
        order += options
        r = {p: run_one(entry, cfg, p) for p in order}
        r = {"object_id": entry.object_id, "family": entry.family, **r,
             "identical": r["base"]["sha256"] == r["new"]["sha256"]}
        for p in options:
            r[f"{p}_vs_base"] = compare_labels(r["base"]["labels"], r[p]["labels"])
        for p in paths:
            r[p].pop("labels")
        rows.append(r)
        opt = "".join(f"  {p} {r[p]['cpu_s']:6.1f} CPU-s x{r['base']['cpu_s'] / r[p]['cpu_s']:.2f}"
                      for p in options)
        print(f"{entry.object_id:>8} {entry.family:<13} {r['new']['n_grasps']:3d} grasps "
              f"{r['new']['labelled']:3d} labelled  base {r['base']['cpu_s']:6.1f} CPU-s  "
              f"new {r['new']['cpu_s']:6.1f} CPU-s  x{r['base']['cpu_s'] / r['new']['cpu_s']:.2f}"
              f"  identical {r['identical']}{opt}", flush=True)
    res = {}
    for p in paths:
        cpu = sum(r[p]["cpu_s"] for r in rows)
        lab = sum(r[p]["labelled"] for r in rows)
        st = {s: sum(r[p]["stages_s"][s] for r in rows) for s in STAGES}
        res[p] = {"cpu_s": cpu, "labelled": lab, "grasps": sum(r[p]["n_grasps"] for r in rows),
                  "labels": sum(r[p]["n_labels"] for r in rows),
                  "labelled_per_cpu_s": lab / cpu, "stages_s": st}
        per = f"{lab / cpu:.3f}" if lab else "n/a"

        split_txt = ", ".join(f"{s} {v:.1f} s ({100 * v / cpu:.0f} %)" for s, v in st.items())
        print(f"{p}: {lab} labelled grasps in {cpu:.1f} CPU-s = {per} labelled "
              f"grasps / CPU-s ({cpu / max(lab, 1):.3f} CPU-s each; 2 cores: "
              f"{2 * lab / cpu:.2f} / s)\n  stages: {split_txt}")
    same = all(r["identical"] for r in rows)
    # the same labelled grasps on both paths (identical labels): the ratio of the CPU times
    ratio = res["base"]["cpu_s"] / res["new"]["cpu_s"]
    print(f"ratio new / base (labelled grasps per CPU-s): {ratio:.3f} x; labels identical "
          f"on all {len(rows)} objects: {same}")
    for p in options:
        o = res[f"{p}_vs_base"] = summarise_comparison([r[f"{p}_vs_base"] for r in rows])
        print(f"{p}: x{res[p]['labelled_per_cpu_s'] / res['base']['labelled_per_cpu_s']:.3f} "
              f"labelled grasps per CPU-s vs base; "
              + comparison_text(p, o))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"objects": rows, "totals": res, "ratio": ratio,
                                         "identical": same,
                                         "config": cfg.to_dict()}, indent=1))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
