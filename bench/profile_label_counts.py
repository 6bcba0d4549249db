"""Where one object's label work goes, in counts (issue 22's profile): the sampler's candidates
by outcome, the holding checks by outcome, MuJoCo steps per phase, F_g^max's solves in the
checks and in the label step, and the solves that drew from their generator (CMA-ES ran).

A profile, not a benchmark (no baseline ratio): ``label_object`` of the package with the
default ``LabelConfig`` (seed 0), the counts taken by wrapping the package's functions.

    OMP_NUM_THREADS=1 scripts/tmd python bench/profile_label_counts.py [--objects 0,7]
        [--candidates 128] [--certify-rtol 1e-3]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import Counter
from dataclasses import replace


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="0,7", help="procedural indices, comma-separated")
    ap.add_argument("--candidates", type=int, default=128)
    ap.add_argument("--certify-rtol", type=float, default=None,
                    help="LabelConfig.solver_certify_rtol (default: off)")
    args = ap.parse_args(argv)
    logging.getLogger("tmd_torque").setLevel(logging.ERROR)
    import mujoco

    import tmd_torque.grasps.sampler as sampler
    import tmd_torque.optimizer.fg_max as fgm
    import tmd_torque.optimizer.solver as solver
    import tmd_torque.sim.protocol as protocol
    from tmd_torque.data import split
    from tmd_torque.data.labels import LabelConfig, label_object

    cfg = LabelConfig(seed=0, n_candidates=args.candidates,
                      solver_certify_rtol=args.certify_rtol)
    c = Counter()
    where = {"phase": "other", "check": False}
    steps = Counter()
    cpu = Counter()

    def wrap_owner(owner, name, fn):
        orig = getattr(owner, name)
        setattr(owner, name, fn(orig))

    def sim_step(orig):
        def f(self, n):
            steps[where["phase"]] += n
            return orig(self, n)
        return f

    def phase(name, orig):
        def f(*a, **k):
            old, where["phase"] = where["phase"], name
            t = time.process_time()
            try:
                return orig(*a, **k)
            finally:
                cpu[name] += time.process_time() - t
                where["phase"] = old
        return f

    wrap_owner(protocol.GraspSimulation, "_step", sim_step)
    orig_close = protocol.GraspSimulation.close
    protocol.GraspSimulation.close = lambda self: phase(
        "protocol closing (check)" if where["check"] else "protocol closing (label)",
        orig_close)(self)
    protocol.GraspSimulation.apply_torques = phase("torques on table",
                                                   protocol.GraspSimulation.apply_torques)
    protocol.GraspSimulation._hold_phase = phase("hold", protocol.GraspSimulation._hold_phase)
    scene_close = sampler.ClosingScene.close

    def proposal_close(self, *a, **k):
        d = self.data
        t0 = d.time
        try:
            return phase("proposal closing", scene_close)(self, *a, **k)
        finally:
            steps["proposal closing"] += int(round((d.time - t0) / self.model.opt.timestep))
    sampler.ClosingScene.close = proposal_close
    sampler._default_score = phase("epsilon score", sampler._default_score)
    check = sampler.protocol_check

    def protocol_check(*a, **k):
        where["check"] = True
        try:
            b = check(*a, **k)
            c[f"check {sampler.check_outcome(b, a[3].min_fg_max_n)}"] += 1
            return b
        finally:
            where["check"] = False
    sampler.protocol_check = protocol_check
    fg = fgm.fg_max

    def fg_max(*a, **k):
        t = time.process_time()
        r = fg(*a, **k)
        key = "check" if where["check"] else "label"
        cpu[f"F_g^max ({key})"] += time.process_time() - t
        c[f"F_g^max calls ({key})"] += 1
        c[f"F_g^max solves ({key})"] += r.n_solves
        c[f"F_g^max stopped_by {r.stopped_by or r.message} ({key})"] += 1
        return r
    fgm.fg_max = fg_max
    body = solver._solve

    def _solve(problem, w, rng, opts, hints, t0):
        s0 = rng.bit_generator.state
        r = body(problem, w, rng, opts, hints, t0)
        c["solves run"] += 1
        c["solves that drew from the generator"] += rng.bit_generator.state != s0
        return r
    solver._solve = _solve
    top = solver.solve

    def solve(*a, **k):
        c["solve calls"] += 1
        return top(*a, **k)
    solver.solve = solve
    fgm.solve = solve
    stats = {}
    orig_sc = sampler.sample_candidates

    def sample_candidates(*a, **k):
        k["stats"] = k.get("stats") if k.get("stats") is not None else {}
        out = orig_sc(*a, **k)
        for t, v in k["stats"].items():
            for kk, vv in v.items():
                stats[f"candidates {kk} ({t})"] = stats.get(f"candidates {kk} ({t})", 0) + vv
        return out
    sampler.sample_candidates = sample_candidates
    label_object(split.procedural_entry(0), replace(cfg, n_candidates=8))   # numba, imports
    for d in (c, steps, cpu, stats):
        d.clear()
    t0 = time.process_time()
    out = {}
    for k in (int(x) for x in args.objects.split(",")):
        _, s = label_object(split.procedural_entry(k), cfg)
        out[f"proc-{k}"] = {"grasps": s["n_grasps"], "labels": s["n_labels"],
                            "times_s": {a: round(b, 2) for a, b in s["times"].items()}}
    total = time.process_time() - t0
    print(json.dumps({"objects": out, "cpu_s": round(total, 2), "counts": dict(c),
                      "candidates": stats, "mujoco_steps": dict(steps),
                      "cpu_s_by_part": {a: round(b, 2) for a, b in cpu.items()},
                      "mujoco": mujoco.__version__}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
