"""The main job's final weight estimate under three machine conditions (docs/EVALUATION.md).

Runs the demo's main job (``scripts/tmd bringup --demo --predictor network --demo-args
"--grasp-file G"``, what ``make demo`` runs) N times in each condition and prints, per run, the
final F_g estimate, the object's true weight (which the suite never sees) and
|estimate - weight|, and the maximum per condition and object. Conditions:

quiet  the suite alone (the machine as it is; the load average is printed with every run).
cold   a cold start: every run in new processes (as every condition) with empty caches: Python's
       bytecode (``PYTHONPYCACHEPREFIX`` at a fresh empty folder: every module, the project's
       and its dependencies', is compiled again, as in a fresh clone or a fresh venv), numba's
       compiled kernels (``NUMBA_CACHE_DIR``) and the object decompositions
       (``TMD_COACD_CACHE``) in fresh empty folders. (The OS page cache is not dropped.)
busy   a busy loop (``python -c "while True: pass"``) started by the bench before the suite and
       pinned to the last CPU, stopped after the run.

    scripts/tmd python bench/bench_demo_estimate.py --runs 5
    scripts/tmd python bench/bench_demo_estimate.py --runs 2 --conditions busy \\
        --grasp-file grasps/ycb_016_pear.json --out out/bench_demo_estimate_pear.json
    scripts/tmd python bench/bench_demo_estimate.py --bringup-args=--wall-clock   # old clock
    scripts/tmd python bench/bench_demo_estimate.py --workspace /tmp/base   # another checkout

Every run's suite is on a DDS domain of its own (``ROS_DOMAIN_ID`` from the environment, else
1 + pid % 100, localhost discovery, as test/conftest.py): other suites on the machine must not
join it. A run whose suite does not come up (no demo result: on a loaded machine a cold start
can exceed bringup's ``--wait-s`` 600) is recorded and tried once more. Results go to ``--out``
(JSON, rewritten atomically after every run; a rerun with the same file skips the runs it
already holds: resumable). Exit status 0 if every run lifted its
object and stayed within ``--goal-n`` (default 0.5 N).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = ("quiet", "cold", "busy")
DEFAULT_GRASPS = "grasps/ycb_021_bleach_cleanser.json"  # the Makefile's DEMO_GRASPS


def demo_result(stdout: str) -> dict | None:
    """The demo's JSON result (printed from a line ``{`` to a line ``}``) in bringup's output."""
    lines = stdout.splitlines()
    for i in range(len(lines) - 1, -1, -1):
        if lines[i] == "}":
            for j in range(i, -1, -1):
                if lines[j] == "{":
                    try:
                        return json.loads("\n".join(lines[j:i + 1]))
                    except json.JSONDecodeError:
                        return None
    return None


def busy_loop() -> subprocess.Popen:
    """``python -c "while True: pass"`` pinned to the last CPU."""
    cpu = (os.cpu_count() or 1) - 1
    return subprocess.Popen([sys.executable, "-c", "while True: pass"],
                            preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))


def run_once(condition: str, grasp_file: str, bringup_args: list[str], timeout_s: float,
             root: Path = ROOT) -> dict:
    env = dict(os.environ)
    # the suite's DDS traffic on a domain of its own (other suites may run on this machine),
    # as test/conftest.py isolates the tests
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    tmp = tempfile.mkdtemp(prefix=f"bench_demo_{condition}_")
    if condition == "cold":
        for var in ("PYTHONPYCACHEPREFIX", "NUMBA_CACHE_DIR", "TMD_COACD_CACHE"):
            env[var] = os.path.join(tmp, var.lower())
            os.makedirs(env[var])
    demo_args = f"--grasp-file {shlex.quote(grasp_file)} --out {shlex.quote(tmp)}"
    cmd = [str(root / "scripts" / "tmd"), "bringup", "--demo", "--predictor", "network",
           "--wait-s", "600",
           "--demo-args", demo_args, *bringup_args]
    load_before = os.getloadavg()[0]
    busy = busy_loop() if condition == "busy" else None
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, cwd=root, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True,
                              timeout=timeout_s)
        out, rc = proc.stdout, proc.returncode
    except subprocess.TimeoutExpired as err:
        out, rc = (err.stdout or b"").decode() if isinstance(err.stdout, bytes) else (
            err.stdout or ""), "timeout"
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    wall_s = time.monotonic() - t0
    Path(tmp, "bringup.log").write_text(out)
    res = demo_result(out) or {}
    row = {"condition": condition, "grasp_file": grasp_file, "rc": rc,
           "wall_s": round(wall_s, 1), "load_1min_before": round(load_before, 2),
           "load_1min_after": round(os.getloadavg()[0], 2),
           "log": str(Path(tmp, "bringup.log"))}
    for key in ("ok", "lifted", "f_g_estimate_n", "true_weight_n", "estimate_minus_weight_n",
                "time_to_lift_s", "time_to_lift_clock_s", "ramp_reason", "hand_rise_mm",
                "object_rise_mm", "error"):
        if key in res:
            row[key] = res[key]
    if "estimate_minus_weight_n" in res:
        row["abs_error_n"] = abs(res["estimate_minus_weight_n"])
    else:
        row["tail"] = out[-2000:]
    return row


def _write(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(rows, indent=1))
    os.replace(tmp, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per condition and object")
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS),
                        choices=CONDITIONS)
    parser.add_argument("--grasp-file", nargs="+", default=[DEFAULT_GRASPS],
                        help="grasp files (objects) to run, each in every condition")
    parser.add_argument("--bringup-args", default="",
                        help="extra bringup arguments, e.g. --wall-clock")
    parser.add_argument("--workspace", default=str(ROOT),
                        help="the checkout whose suite runs (set up with scripts/setup.sh; "
                             "default this one), e.g. a worktree of an earlier commit")
    parser.add_argument("--timeout-s", type=float, default=1200.0, help="per run (s)")
    parser.add_argument("--goal-n", type=float, default=0.5)
    parser.add_argument("--out", default="out/bench_demo_estimate.json")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = json.loads(out.read_text()) if out.exists() else []
    bringup_args = shlex.split(args.bringup_args)
    print(f"cpus {os.cpu_count()}, workspace {args.workspace}, bringup args {bringup_args}, "
          f"results {out}", flush=True)
    # interleaved (run 1 of each condition, then run 2, ...): a drift of the shared machine's
    # load spreads over all conditions instead of falling on one
    for k in range(args.runs):
        for grasp_file in args.grasp_file:
            for condition in args.conditions:
                tried = [r for r in rows if r["condition"] == condition
                         and r["grasp_file"] == grasp_file]
                done = [r for r in tried if "f_g_estimate_n" in r]
                # a run whose suite did not come up (no result) is tried once more
                if len(done) > k or len(tried) - len(done) >= 2:
                    continue
                row = run_once(condition, grasp_file, bringup_args, args.timeout_s,
                               Path(args.workspace).resolve())
                rows.append(row)
                _write(out, rows)
                print(f"{condition:5s} {Path(grasp_file).stem:28s} run {k + 1}: estimate "
                      f"{row.get('f_g_estimate_n')} N, weight {row.get('true_weight_n')} N, "
                      f"|err| {row.get('abs_error_n')} N, lifted {row.get('lifted')}, "
                      f"load {row['load_1min_before']} -> {row['load_1min_after']}, "
                      f"{row['wall_s']} s" + (f", error {row.get('error')}" if
                                              row.get("error") else ""), flush=True)
    ok = True
    print("\ncondition  object                        runs  max |estimate - weight| (N)  "
          "mean load")
    for grasp_file in args.grasp_file:
        for condition in args.conditions:
            sel = [r for r in rows if r["condition"] == condition
                   and r["grasp_file"] == grasp_file and "f_g_estimate_n" in r][:args.runs]
            failed = sum(1 for r in rows if r["condition"] == condition
                         and r["grasp_file"] == grasp_file and "f_g_estimate_n" not in r)
            errs = [r.get("abs_error_n") for r in sel]
            worst = None if None in errs or not errs else max(errs)
            load = sum(r["load_1min_before"] for r in sel) / max(1, len(sel))
            ok &= worst is not None and worst <= args.goal_n and all(
                r.get("lifted") for r in sel)
            print(f"{condition:9s}  {Path(grasp_file).stem:28s}  {len(sel):4d}  "
                  f"{worst if worst is not None else 'none':>27}  {load:9.2f}"
                  + (f"  ({failed} run(s) without a result: the suite did not come up)"
                     if failed else ""))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
