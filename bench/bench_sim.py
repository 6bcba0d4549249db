"""Benchmark: speed of the simulated protocol (paper Sec. V-A) and of one F'_g sweep (Sec. V-B).

    OMP_NUM_THREADS=1 python bench/bench_sim.py [--repeats 3] [--f-g 5.0] [--step 0.5]

On one core (MuJoCo steps single-threaded) it prints, for the example box grasp
(``tmd_torque.sim.examples``) as the exact box primitive and as a convex mesh of the same size
(a boxy superquadric, MuJoCo mesh-box collisions):

- the real-time factor of one protocol run (``run_grasp``, baseline-scaled at F_g): simulated
  seconds per wall second, and its ratio to a baseline measured in the same run: bare
  ``mj_step`` of the same scene with the hand holding the object (no Python in the loop),
- the wall time of one full F'_g sweep (step ``--step``, F' in [0, F_g + 10 N]) and its
  simulated time, i.e. how much faster than real time the sweep runs.

Medians over ``--repeats`` (bounded: repeats x (1 run + 1 sweep + 1 s of bare stepping) per
object).
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco

from tmd_torque.objects.loader import load_object
from tmd_torque.sim.examples import BOX_SIZE_M, box_pinch_grasp
from tmd_torque.sim.protocol import GraspSimulation, run_grasp, sweep
from tmd_torque.sim.settings import SimSettings
from tmd_torque.torques import BaselineScaled


def _bare_steps_per_s(grasp, obj, settings, n_steps: int) -> float:
    """mj_step rate of the scene in the held state (the contacts of a hold phase)."""
    sim = GraspSimulation(grasp, obj, settings=settings)
    sim.close()
    sim.apply_torques(BaselineScaled()(None, 5.0))
    m, d = sim.model, sim.data
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n_steps)
    return n_steps / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--f-g", type=float, default=5.0)
    ap.add_argument("--step", type=float, default=0.5)
    args = ap.parse_args(argv)
    if args.repeats < 1:
        raise SystemExit("--repeats must be >= 1")
    st = SimSettings()
    x, y, z = BOX_SIZE_M
    objects = {
        "box primitive": load_object(f"box:{x},{y},{z};mass=0.2"),
        "box-like mesh": load_object(f"superquadric:{x / 2},{y / 2},{z / 2},0.3,0.3;mass=0.2"),
    }
    src = BaselineScaled()
    print(f"timestep {st.timestep_s * 1e3:g} ms, control {st.control_hz:g} Hz, hold "
          f"{st.hold_time_s:g} s, F_g = {args.f_g:g} N, sweep step {args.step:g} N, "
          f"{args.repeats} repeats (medians)")
    for label, obj in objects.items():
        grasp = box_pinch_grasp(obj)
        n_bare = round(1.0 / st.timestep_s)
        bare = statistics.median(_bare_steps_per_s(grasp, obj, st, n_bare)
                                 for _ in range(args.repeats))
        runs = [run_grasp(grasp, obj, src, args.f_g, settings=st) for _ in range(args.repeats)]
        rtf_run = statistics.median(r.sim_time_s / r.wall_time_s for r in runs)
        steps_per_s_run = statistics.median(r.sim_time_s / st.timestep_s / r.wall_time_s
                                            for r in runs)
        sweeps = [sweep(grasp, obj, src, args.f_g, args.step, settings=st)
                  for _ in range(args.repeats)]
        wall_sw = statistics.median(s.wall_time_s for s in sweeps)
        sim_sw = statistics.median(s.sim_time_s for s in sweeps)
        s0 = sweeps[0]
        print(f"\n[{label}] contacts at closing {runs[0].n_contacts}, "
              f"broke at F_g: {runs[0].broke}")
        print(f"  bare mj_step (held state):   {bare:9.0f} steps/s = "
              f"{bare * st.timestep_s:6.1f} x real time")
        print(f"  protocol run (run_grasp):    {steps_per_s_run:9.0f} steps/s = "
              f"{rtf_run:6.1f} x real time  ({runs[0].sim_time_s:.2f} s simulated; "
              f"ratio to bare stepping {steps_per_s_run / bare:.2f})")
        print(f"  F'_g sweep ({len(s0.forces_n)} forces):      wall {wall_sw:6.2f} s for "
              f"{sim_sw:5.1f} s simulated = {sim_sw / wall_sw:6.1f} x real time; "
              f"F'_g = {s0.f_prime_n} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
