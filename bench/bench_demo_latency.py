"""The torque predictor's latency goals in the running suite, over whole ``make demo`` runs.

Each run is the main job as a user runs it (``bringup --demo --predictor network`` on the demo's
grasp file), and its printed ``predictor_latency`` is collected: a new grid (the per-grid work,
encoder and contact field, plus the first step on it: encoder + features + head) p50 / p99 over
every grid since the node's configure, and a torque message on the cached grid p50 / p99 / max
over every message of the run from the first. Goals: new grid p99 < 2 ms, cached grid p99 <
0.5 ms.

Conditions, in alternation within each repeat (the same machine state for each):

    quiet    nothing added
    loaded   a busy loop (``python -c "while True: pass"``) pinned to the last CPU with taskset

and, in each, the node's warm-up off (``network_warm_up_rounds:=0``, the node as it was: the
runtime's first inferences in its first grid and messages) and on (the default). The ratio
on / off within a condition is the warm-up's effect under the same load.

    scripts/tmd python bench/bench_demo_latency.py [--repeats 1] [--conditions quiet loaded]
        [--warm-up both|on|off]
        [--grasp-file grasps/ycb_021_bleach_cleanser.json] [--out out/bench_demo_latency.json]

Each demo runs on its own ROS_DOMAIN_ID (another suite on the machine must not join it), with
bringup's ``--wait-s 180`` (a loaded machine starts the nodes slowly).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from tmd_torque.atomic import atomic_write_text

#: a node's log line in bringup's output (``[torque_predictor] [INFO] ...``) or bringup's own
_LOG_LINE = re.compile(r"^(\[[A-Za-z0-9_]+\] |bringup: )")
KEYS = ("new_grid_p50_ms", "new_grid_p99_ms", "cached_grid_p50_ms", "cached_grid_p99_ms",
        "cached_grid_max_ms")


def demo_result(text: str) -> dict:
    """The demo's JSON result from bringup's output (the node logs interleaved are dropped)."""
    lines = [ln for ln in text.splitlines() if not _LOG_LINE.match(ln)]
    start = max((i for i, ln in enumerate(lines) if ln == "{"), default=None)
    if start is None:
        raise ValueError("the demo printed no result")
    end = next(i for i in range(start, len(lines)) if lines[i] == "}")
    return json.loads("\n".join(lines[start:end + 1]))


def busy_loop() -> subprocess.Popen:
    """A busy loop on the last CPU (taskset where available)."""
    cmd = [sys.executable, "-c", "while True: pass"]
    if shutil.which("taskset"):
        cmd = ["taskset", "-c", str((os.cpu_count() or 1) - 1), *cmd]
    return subprocess.Popen(cmd)


def run_demo(grasp_file: str, warm_up: bool, domain: int, timeout_s: float) -> dict:
    cmd = [sys.executable, "-m", "tmd_torque.ros.bringup", "--demo", "--predictor", "network",
           "--wait-s", "180", "--demo-args", f"--grasp-file {grasp_file}"]
    if not warm_up:
        cmd += ["--ros-args", "-p", "torque_predictor:network_warm_up_rounds:=0"]
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    t0 = time.monotonic()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout_s)
    try:
        doc = demo_result(res.stdout)
    except (ValueError, StopIteration) as err:
        return {"error": f"no demo result ({err}); exit {res.returncode}",
                "tail": res.stdout[-2000:] + res.stderr[-2000:]}
    return {**doc.get("predictor_latency", {}), "ok": doc.get("ok"),
            "demo_error": doc.get("error"), "wall_s": round(time.monotonic() - t0, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--conditions", nargs="+", default=["quiet", "loaded"],
                    choices=["quiet", "loaded"])
    ap.add_argument("--grasp-file", default="grasps/ycb_021_bleach_cleanser.json")
    ap.add_argument("--timeout-s", type=float, default=400.0)
    ap.add_argument("--warm-up", choices=["both", "on", "off"], default="both",
                    help="the node's warm-up: off then on in each condition (both), or one")
    ap.add_argument("--out", default="out/bench_demo_latency.json")
    args = ap.parse_args(argv)
    rows = []
    domain = 215 + os.getpid() % 17  # 215..231: beside the tests' 1..100
    for rep in range(args.repeats):
        for cond in args.conditions:
            for warm in {"both": (False, True), "on": (True,), "off": (False,)}[args.warm_up]:
                load = busy_loop() if cond == "loaded" else None
                try:
                    row = run_demo(args.grasp_file, warm, domain, args.timeout_s)
                finally:
                    if load is not None:
                        load.kill()
                        load.wait()
                row.update(repeat=rep, condition=cond, warm_up=warm,
                           load_avg_1min=round(os.getloadavg()[0], 2))
                rows.append(row)
                print(json.dumps(row), flush=True)
    print(f"{'condition':9s} {'warm-up':7s} {'new p50':>8s} {'new p99':>8s} {'grids':>5s} "
          f"{'cached p50':>10s} {'cached p99':>10s} {'cached max':>10s} {'msgs':>5s} "
          f"{'load':>5s}")
    for r in rows:
        if "error" in r:
            print(f"{r['condition']:9s} {'on' if r['warm_up'] else 'off':7s} {r['error']}")
            continue
        print(f"{r['condition']:9s} {'on' if r['warm_up'] else 'off':7s} "
              f"{r['new_grid_p50_ms']:7.3f}ms {r['new_grid_p99_ms']:7.3f}ms {r['new_grids']:5d} "
              f"{r['cached_grid_p50_ms']:9.3f}ms {r['cached_grid_p99_ms']:9.3f}ms "
              f"{r['cached_grid_max_ms']:9.3f}ms {r['torque_messages']:5d} "
              f"{r['load_avg_1min']:5.1f}")
    for cond in args.conditions:
        for key in ("new_grid_p99_ms", "cached_grid_p99_ms"):
            if args.warm_up != "both":
                continue
            pairs = [(a[key], b[key]) for a, b in zip(
                [r for r in rows if r["condition"] == cond and not r["warm_up"]],
                [r for r in rows if r["condition"] == cond and r["warm_up"]], strict=True)
                if a.get(key) and b.get(key)]
            if pairs:
                ratios = ", ".join(f"{b / a:.2f}x" for a, b in pairs)
                print(f"{cond}: {key} warm-up on / off: {ratios}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
