"""The main job's final weight estimate under three machine conditions (docs/EVALUATION.md).

Runs the demo's main job (``scripts/tmd bringup --demo --predictor network --demo-args
"--grasp-file G"``, what ``make demo`` runs) N times in each condition (``--runs``, default 5)
and prints, per run, the final F_g estimate, the object's true weight (which the suite never
sees) and |estimate - weight|; then per condition and object: the runs, the ok share (the demo's
own verdict: lifted, torques within limits; a run without a result counts as not ok), estimate -
weight mean / min / max, the largest |estimate - weight|, torque_predictor's whole-run latency
p99s (a new grid, a message on the cached grid: the worst run) and the range of the 1-minute
load average before the runs. Conditions:

quiet  the suite alone (the machine as it is: on a shared machine not quiet; the load average
       says how loaded).
cold   the first run after setup, emulated: new processes (as every condition) with every cache
       of a fresh clone empty: Python's bytecode (``PYTHONPYCACHEPREFIX`` at a fresh empty
       folder: every module, the project's and its dependencies', is compiled again, as in a
       fresh clone or a fresh venv), numba's compiled kernels (``NUMBA_CACHE_DIR``: the
       voxelizer's, the contact field's and the head's kernels compile again, tens of seconds
       under load) and the object decompositions (``TMD_COACD_CACHE``) in fresh empty folders.
       (The OS page cache is not dropped; the network's weights are read from the checkout,
       whose runtimes keep no cache on disk.)
busy   a busy loop (``python -c "while True: pass"``) started by the bench before the suite and
       pinned to the last CPU, stopped after the run.

    scripts/tmd python bench/bench_demo_estimate.py                       # 5 x 3 conditions
    scripts/tmd python bench/bench_demo_estimate.py --runs 3 --conditions quiet busy
    scripts/tmd python bench/bench_demo_estimate.py --runs 2 --conditions busy \\
        --grasp-file grasps/ycb_016_pear.json --out out/bench_demo_estimate_pear.json
    scripts/tmd python bench/bench_demo_estimate.py --bringup-args=--wall-clock   # old clock
    scripts/tmd python bench/bench_demo_estimate.py --workspace /tmp/base   # another checkout

Every run's suite is on a DDS domain of its own (``ROS_DOMAIN_ID`` from the environment, else
1 + pid % 100, localhost discovery, as test/conftest.py): other suites on the machine must not
join it. A run whose suite does not come up (no demo result: on a loaded machine a cold start
can exceed bringup's ``--wait-s`` 600) is recorded and tried once more. Each run's whole output
(the nodes' logs and the demo's JSON) is kept in ``bringup.log`` of its temporary folder (the
row's ``log``). Results go to ``--out`` (JSON, rewritten atomically after every run; a rerun
with the same file skips the runs it already holds: resumable). Exit status 0 if every run of
every condition was ok and within ``--goal-n`` (default 0.5 N).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = ("quiet", "cold", "busy")
#: a node's log line in bringup's output (``[torque_predictor] [INFO] ...``) or bringup's own
_LOG_LINE = re.compile(r"^(\[[A-Za-z0-9_]+\] |bringup: )")
LATENCY_KEYS = ("new_grid_p99_ms", "cached_grid_p99_ms")
DEFAULT_GRASPS = "grasps/ycb_021_bleach_cleanser.json"  # the Makefile's DEMO_GRASPS


def demo_result(stdout: str) -> dict | None:
    """The demo's JSON result (printed from a line ``{`` to a line ``}``) in bringup's output
    (the nodes' log lines, which may fall between its lines, dropped)."""
    lines = [ln for ln in stdout.splitlines() if not _LOG_LINE.match(ln)]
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
    row = _row_from_result({
        "condition": condition, "grasp_file": grasp_file, "rc": rc, "wall_s": round(wall_s, 1),
        "load_1min_before": round(load_before, 2),
        "load_1min_after": round(os.getloadavg()[0], 2),
        "log": str(Path(tmp, "bringup.log"))}, res)
    if "estimate_minus_weight_n" not in res:
        row["tail"] = out[-2000:]
    return row


def _row_from_result(row: dict, res: dict) -> dict:
    """The run's row with the demo result's numbers (``res``: its JSON)."""
    for key in ("ok", "lifted", "f_g_estimate_n", "true_weight_n", "estimate_minus_weight_n",
                "time_to_first_torques_s", "time_to_lift_s", "time_to_lift_clock_s",
                "ramp_state", "ramp_reason", "hand_rise_mm", "object_rise_mm",
                "torques_within_limits", "error"):
        if key in res:
            row[key] = res[key]
    for key in LATENCY_KEYS:  # torque_predictor's whole-run latency (grasp_lift_demo)
        row[key] = (res.get("predictor_latency") or {}).get(key)
    if "estimate_minus_weight_n" in res:
        row["abs_error_n"] = abs(res["estimate_minus_weight_n"])
    return row


def _complete(row: dict) -> dict:
    """A row of an earlier version of this bench, completed from its kept log (the keys it
    did not record yet, e.g. the latency p99s)."""
    log = row.get("log")
    if all(k in row for k in LATENCY_KEYS) or not log or not Path(log).exists():
        return row
    return _row_from_result(dict(row), demo_result(Path(log).read_text()) or {})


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
    parser.add_argument("--summary-only", action="store_true",
                        help="run nothing: print the table of the runs --out holds")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = [_complete(r) for r in json.loads(out.read_text())] \
        if out.exists() else []
    bringup_args = shlex.split(args.bringup_args)
    print(f"cpus {os.cpu_count()}, workspace {args.workspace}, bringup args {bringup_args}, "
          f"results {out}", flush=True)
    # interleaved (run 1 of each condition, then run 2, ...): a drift of the shared machine's
    # load spreads over all conditions instead of falling on one
    for k in range(0 if args.summary_only else args.runs):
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
    print(f"\nper condition (runs with a result; goal |estimate - weight| <= {args.goal_n} N; "
          "load: the 1-minute load average before each run; latency: torque_predictor's "
          "whole-run p99, the worst run)")
    print(f"{'condition':9s}  {'object':26s}  {'runs':>4s}  {'ok':>5s}  "
          f"{'est-weight mean / min / max (N)':>31s}  {'max |err|':>9s}  "
          f"{'new grid p99':>12s}  {'cached p99':>10s}  {'load':>11s}")
    for grasp_file in args.grasp_file:
        for condition in args.conditions:
            sel = [r for r in rows if r["condition"] == condition
                   and r["grasp_file"] == grasp_file and "f_g_estimate_n" in r][:args.runs]
            failed = [r for r in rows if r["condition"] == condition
                      and r["grasp_file"] == grasp_file and "f_g_estimate_n" not in r]
            ok &= bool(sel) and not failed
            errs = [r["estimate_minus_weight_n"] for r in sel]
            worst = max((abs(e) for e in errs), default=None)
            ok &= worst is not None and worst <= args.goal_n and all(r.get("ok") for r in sel)
            n_ok = sum(1 for r in sel if r.get("ok"))
            loads = [r["load_1min_before"] for r in sel + failed]

            def p99(key, runs=sel):
                v = [r[key] for r in runs if r.get(key) is not None]
                return f"{max(v):.2f} ms" if v else "-"

            est = (f"{sum(errs) / len(errs):+.3f} / {min(errs):+.3f} / {max(errs):+.3f}"
                   if errs else "-")
            print(f"{condition:9s}  {Path(grasp_file).stem:26s}  {len(sel):4d}  "
                  f"{n_ok:2d}/{len(sel) + len(failed):<2d}  {est:>31s}  "
                  f"{worst if worst is not None else '-':>9}  {p99('new_grid_p99_ms'):>12s}  "
                  f"{p99('cached_grid_p99_ms'):>10s}  "
                  f"{(f'{min(loads):.1f}-{max(loads):.1f}' if loads else '-'):>11s}"
                  + (f"  ({len(failed)} run(s) without a result: "
                     f"{'; '.join(str(r.get('error') or r.get('rc')) for r in failed)})"
                     if failed else ""))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
