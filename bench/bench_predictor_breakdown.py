"""Where torque_predictor's time goes, per message: spans of the node's real callbacks, in-process.

The node (``TorquePredictorNode``, predictor ``network``, the shipped weights, the default
runtime and options) is built in this process and its callbacks are called directly on one
thread, as its executor would call them, with messages made here (no DDS delivery, so that the
numbers are the node's own work even on a loaded machine):

    new grid       ``_on_grid(SdfGrid)``: validation and conversion, the network's per-grid
                   work (``NetworkPredictor.encode``: the input scaling, the runtime's encoder,
                   the contact featurizer's and the split head's bind); then the first step
    cached step    ``_on_joint_state`` + ``_on_hand_pose`` (decode and validation of the two
                   input messages) and ``_on_timer`` (grid cache lookup, the pose features, the
                   contact features (Pinocchio pass + the compiled kernels), the head, the
                   clamp, the message and ``publish``)

Every part is a span: the function is wrapped (``Spans.wrap``) so that each call records its
wall time (``time.perf_counter_ns``) and its thread CPU time (``time.thread_time_ns``), inclusive
and exclusive of the spans inside it. Wall time well above CPU time is time the thread did not
run (preemption, page faults, waiting): contention, not work. ``goal`` rows are the numbers the
latency goals are judged on: the node's own ``compute_time_s`` of each torque message (a step on
the cached grid) and its ``new_grid_latency`` (per-grid work + the first step).

The wrapping costs about 1 us per span; the ``whole (plain)`` rows time the same callbacks
unwrapped, alternating with the wrapped rounds, to show it.

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_predictor_breakdown.py [--grids 20]
        [--steps 25] [--period-ms 0] [--load] [--pin-cpu 0] [--fifo 50] [--compare]
        [--out out/predictor_breakdown.json]

``--compare`` alternates the grids between the path of today and the previous one (the dense
head by blocks, ``SplitHead(sparse=False)``, and scipy's ``pose_features``), unwrapped, and
prints the ratios of their goal numbers measured in the same run.

``--load`` runs a busy loop (``python -c "while True: pass"``) pinned with taskset to the other
CPU than ``--pin-cpu`` (this process is pinned to ``--pin-cpu`` with ``os.sched_setaffinity``);
``--period-ms`` sleeps between steps as the node's 50 Hz timer does (its caches then cool down as
in the suite); the 1-minute load average is printed with each table.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PERF = time.perf_counter_ns
CPU = time.thread_time_ns


class Spans:
    """Nested timing spans: ``wrap(owner, name, label)`` replaces ``owner.name`` by a wrapper
    that records (wall, cpu) ns per call, inclusive, and exclusive of the wrapped calls inside
    it, into the current ``event`` (one top-level callback)."""

    def __init__(self) -> None:
        self._stack: list[list[int]] = []  # per open span: [child wall, child cpu]
        self.event: dict[str, list[int]] | None = None
        self._undo: list[tuple[object, str, object]] = []

    def wrap(self, owner, name: str, label: str) -> None:
        inner = getattr(owner, name)
        stack = self._stack

        def timed(*args, **kwargs):
            child = [0, 0]
            stack.append(child)
            w0, c0 = PERF(), CPU()
            try:
                return inner(*args, **kwargs)
            finally:
                w, c = PERF() - w0, CPU() - c0
                stack.pop()
                if stack:
                    stack[-1][0] += w
                    stack[-1][1] += c
                if self.event is not None:
                    e = self.event.setdefault(label, [0, 0, 0, 0])
                    e[0] += w - child[0]
                    e[1] += c - child[1]
                    e[2] += w
                    e[3] += c

        own = vars(owner)
        self._undo.append((owner, name, name in own, own.get(name)))
        _set(owner, name, timed)

    def unwrap_all(self) -> None:
        for owner, name, had, before in reversed(self._undo):
            if had:
                _set(owner, name, before)
            else:
                object.__delattr__(owner, name)
        self._undo.clear()


def _set(owner, name: str, value) -> None:
    """setattr, also on a frozen dataclass (the node's ``Predictor``)."""
    try:
        setattr(owner, name, value)
    except dataclasses.FrozenInstanceError:
        object.__setattr__(owner, name, value)


def quantiles_ms(values_ns) -> dict:
    v = np.asarray(values_ns, dtype=float) * 1e-6
    if not v.size:
        return {"n": 0}
    p50, p99 = np.percentile(v, [50, 99])
    return {"n": int(v.size), "p50_ms": round(float(p50), 4), "p99_ms": round(float(p99), 4),
            "max_ms": round(float(v.max()), 4), "mean_ms": round(float(v.mean()), 4)}


def busy_loop(cpu: int) -> subprocess.Popen:
    cmd = [sys.executable, "-c", "while True: pass"]
    if shutil.which("taskset"):
        cmd = ["taskset", "-c", str(cpu), *cmd]
    return subprocess.Popen(cmd)


def grids_and_states(n_grids: int, seed: int = 0):
    """(grid (48,48,48) m, hand pose (p, quat)) per grid: spheres of 30-45 mm near the palm at
    random offsets (a surface the contact points reach), and the joint-angle path of the steps."""
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    rng = np.random.default_rng(seed)
    c = DEFAULT_GRID.voxel_centres_m()
    out = []
    for _ in range(n_grids):
        centre = np.array([0.01, 0.0, 0.14]) + rng.uniform(-0.01, 0.01, 3)
        r = rng.uniform(0.03, 0.045)
        d = np.linalg.norm(c - centre, axis=-1) - r
        g = np.clip(d, -DEFAULT_GRID.truncation_m, DEFAULT_GRID.truncation_m).astype(np.float32)
        out.append(g)
    return out


def make_node(params: dict):
    import rclpy
    from rclpy.parameter import Parameter

    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode

    if not rclpy.ok():
        rclpy.init()
    base = {"predictor": "network", "f_g_source": "parameter", "f_g_n": 5.0,
            "pin_publishers": False, "max_input_age_s": 10.0}
    base.update(params)
    node = TorquePredictorNode(parameter_overrides=[Parameter(k, value=v)
                                                    for k, v in base.items()])
    if not node.is_active:
        raise RuntimeError(f"node not active: {node.lifecycle_state}")
    return node


def instrument(spans: Spans, node) -> None:
    """Wrap the parts of the node's paths (module docstring)."""
    from tmd_torque import torques
    from tmd_torque.network import model as net_model
    from tmd_torque.network import runtime
    from tmd_torque.ros import conversions as conv

    net = node.predictor.fn.net
    feat = net.featurizer
    w = spans.wrap
    # decode and validation of the inputs
    w(conv, "check_age", "decode: check_age")
    w(conv, "joint_state_positions", "decode: joint_state_positions")
    w(conv, "pose_to_arrays", "decode: pose_to_arrays")
    w(conv, "sdf_grid_array", "grid: sdf_grid_array")
    # the step
    w(node, "_topic_grid", "step: grid cache lookup")
    w(net_model, "pose_features_one", "step: pose_features_one")
    w(runtime, "make_x", "step: make_x")
    w(net, "encode", "step/grid: NetworkPredictor.encode")
    w(runtime, "grid_input", "grid: grid_input (clip, scale)")
    w(net.rt, "encode", "grid: runtime encoder (onnxruntime run)")
    if feat is not None:
        w(feat, "bind", "grid: featurizer.bind")
        w(feat, "features", "step: contact features (rest)")
        w(feat.kin, "contact_link_jacobians", "step: contact: Pinocchio pass")
        w(feat, "_kernel", "step: contact: points kernel")
        w(feat, "_link_kernel", "step: contact: link kernel")
    if net.split_head is not None:
        w(net.split_head, "bind", "grid: split_head.bind")
        w(net.split_head, "run", "step: head (SplitHead.run)")
    w(net, "predict", "step: NetworkPredictor.predict (rest)")
    w(node.predictor, "fn", "step: _NetworkFn (rest)")
    w(node.predictor, "prepare", "grid: NetworkPredictor.encode (rest)")
    w(torques, "predict_safe", "step: predict_safe (checks, clamp)")
    w(torques, "PredictionInput", "step: PredictionInput")
    w(node, "_publish", "publish: make message")
    w(node.torque_pub, "publish", "publish: publish (rmw)")
    for cb in ("_on_grid", "_on_timer", "_on_joint_state", "_on_hand_pose"):
        w(node, cb, f"node: {cb} (rest)")


def run(args) -> dict:
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from tmd_torque.perception.sdf_grid import DEFAULT_GRID
    from tmd_torque.ros import conversions as conv

    node = make_node({})
    grids = grids_and_states(args.grids, args.seed)
    spec_msgs = []
    clock = node.get_clock()
    for g in grids:
        spec_msgs.append(conv.make_sdf_grid(g, DEFAULT_GRID, stamp=clock.now().to_msg(),
                                            frame_id=node.hand_frame))
    names = list(node.joint_names)
    rng = np.random.default_rng(args.seed + 1)

    def joint_msg(q):
        m = JointState()
        m.header.stamp = clock.now().to_msg()
        m.name = names
        m.position = [float(v) for v in q]
        return m

    def pose_msg():
        m = PoseStamped()
        m.header.stamp = clock.now().to_msg()
        m.header.frame_id = node.object_frame
        m.pose.position.z = -0.12
        m.pose.orientation.w = 1.0
        return m

    spans = Spans()
    events: dict[str, list] = collections.defaultdict(list)   # label -> [(wall, cpu), ...]
    parts: dict[str, dict[str, list]] = {"new grid": collections.defaultdict(list),
                                         "cached step": collections.defaultdict(list)}
    goal_cached, goal_new = [], []
    goal_by, goal_new_by = collections.defaultdict(list), collections.defaultdict(list)

    def timed(kind, fn, *a):
        spans.event = {}
        w0, c0 = PERF(), CPU()
        fn(*a)
        w, c = PERF() - w0, CPU() - c0
        ev, spans.event = spans.event, None
        return w, c, ev

    instrument_now = False
    rounds = 0
    net = node.predictor.fn.net
    fast_head = net.split_head
    if args.compare:
        from tmd_torque.network import model as net_model
        from tmd_torque.network.runtime import SplitHead

        fast_pose = net_model.pose_features_one
        previous_head = SplitHead(net.model, sparse=False)
    for gi, gmsg in enumerate(spec_msgs):
        if args.compare:  # alternate the previous path (dense head, scipy's pose) and this one
            previous = gi % 2 == 1
            net.split_head = previous_head if previous else fast_head
            net_model.pose_features_one = (net_model.pose_features if previous else fast_pose)
            instrument_now = False
        else:
            instrument_now = gi % 2 == 0  # alternate wrapped / plain grids
        if instrument_now:
            instrument(spans, node)
        n_before = node.new_grid_latency.count
        w, c, ev = timed("grid", node._on_grid, gmsg)
        first = True
        q0 = np.full(12, 0.4) + rng.uniform(-0.05, 0.05, 12)
        for s in range(args.steps):
            q = q0 + 0.002 * s
            wj, cj, evj = timed("js", node._on_joint_state, joint_msg(q))
            wp, cp, evp = timed("pose", node._on_hand_pose, pose_msg())
            n_pub = node.published
            wt, ct, evt = timed("timer", node._on_timer)
            if node.published != n_pub + 1:
                raise RuntimeError(f"no torques published: {node.waiting_for}")
            goal_cached.append(node.compute_latency._s[-1])
            tag = "wrapped" if instrument_now else "plain"
            if args.compare:
                tag = "previous path" if previous else "this path"
                goal_by[tag].append(node.compute_latency._s[-1])
            if first:
                events[f"new grid: whole ({tag})"].append((w + wt, c + ct))
                if instrument_now:
                    merged = collections.defaultdict(lambda: [0, 0, 0, 0])
                    for e in (ev, evt):
                        for k, v in e.items():
                            for i in range(4):
                                merged[k][i] += v[i]
                    for k, v in merged.items():
                        parts["new grid"][k].append(v)
                first = False
            else:
                events[f"cached step: whole ({tag})"].append((wj + wp + wt, cj + cp + ct))
                events[f"cached step: _on_timer ({tag})"].append((wt, ct))
                if instrument_now:
                    merged = collections.defaultdict(lambda: [0, 0, 0, 0])
                    for e in (evj, evp, evt):
                        for k, v in e.items():
                            for i in range(4):
                                merged[k][i] += v[i]
                    for k, v in merged.items():
                        parts["cached step"][k].append(v)
            if args.period_ms > 0:
                time.sleep(args.period_ms * 1e-3)
            rounds += 1
        if node.new_grid_latency.count != n_before + 1:
            raise RuntimeError("the node counted no new grid")
        goal_new.append(node.new_grid_latency._s[-1])
        if args.compare:
            goal_new_by[tag].append(node.new_grid_latency._s[-1])
        if instrument_now:
            spans.unwrap_all()
    result = {"load_avg_1min": round(os.getloadavg()[0], 2),
              "goal": {"new grid (node's new_grid_latency)":
                       quantiles_ms(np.asarray(goal_new) * 1e9),
                       "cached step (torques' compute_time_s)":
                       quantiles_ms(np.asarray(goal_cached) * 1e9)},
              "whole": {k: {"wall": quantiles_ms([x[0] for x in v]),
                            "cpu": quantiles_ms([x[1] for x in v])} for k, v in events.items()},
              "parts": {path: {k: {"excl_wall": quantiles_ms([x[0] for x in v]),
                                   "excl_cpu": quantiles_ms([x[1] for x in v])}
                               for k, v in d.items()} for path, d in parts.items()}}
    if args.compare:
        net.split_head = fast_head
        net_model.pose_features_one = fast_pose
        result["compare"] = {
            tag: {"cached step (compute_time_s)": quantiles_ms(np.asarray(goal_by[tag]) * 1e9),
                  "new grid (new_grid_latency)":
                  quantiles_ms(np.asarray(goal_new_by[tag]) * 1e9)}
            for tag in goal_by}
    node.destroy_node()
    return result


def print_result(r: dict, title: str) -> None:
    print(f"\n== {title} (load average 1 min {r['load_avg_1min']}) ==")
    for k, v in r["goal"].items():
        print(f"goal  {k:46s} p50 {v['p50_ms']:7.3f}  p99 {v['p99_ms']:7.3f}  "
              f"max {v['max_ms']:7.3f} ms  (n {v['n']})")
    for k, v in r["whole"].items():
        print(f"whole {k:46s} wall p50 {v['wall']['p50_ms']:7.3f} p99 {v['wall']['p99_ms']:7.3f}"
              f" | cpu p50 {v['cpu']['p50_ms']:7.3f} p99 {v['cpu']['p99_ms']:7.3f} ms")
    for tag, d in r.get("compare", {}).items():
        for k, v in d.items():
            print(f"cmp   {tag:14s} {k:31s} p50 {v['p50_ms']:7.3f}  p99 {v['p99_ms']:7.3f}  "
                  f"mean {v['mean_ms']:7.3f} ms  (n {v['n']})")
    if len(r.get("compare", {})) == 2:
        a, b = r["compare"]["this path"], r["compare"]["previous path"]
        for k in a:
            print(f"cmp   this / previous, {k}: p50 {a[k]['p50_ms'] / b[k]['p50_ms']:.2f}x, "
                  f"p99 {a[k]['p99_ms'] / b[k]['p99_ms']:.2f}x")
    for path, d in r["parts"].items():
        print(f"-- {path}: exclusive time per part (ms), wrapped rounds --")
        for k, v in sorted(d.items(), key=lambda kv: -kv[1]["excl_wall"]["mean_ms"]):
            print(f"   {k:46s} wall p50 {v['excl_wall']['p50_ms']:7.4f} p99 "
                  f"{v['excl_wall']['p99_ms']:7.4f} mean {v['excl_wall']['mean_ms']:7.4f} | cpu "
                  f"p50 {v['excl_cpu']['p50_ms']:7.4f} p99 {v['excl_cpu']['p99_ms']:7.4f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", type=int, default=20)
    ap.add_argument("--steps", type=int, default=25, help="torque messages per grid")
    ap.add_argument("--period-ms", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--load", action="store_true", help="busy loop on the other CPU")
    ap.add_argument("--compare", action="store_true",
                    help="alternate grids between this path and the previous one (the dense "
                         "head by blocks, scipy's pose features), unwrapped, and print ratios")
    ap.add_argument("--pin-cpu", type=int, default=None,
                    help="pin this process to this CPU (the busy loop goes to another)")
    ap.add_argument("--fifo", type=int, default=0,
                    help="SCHED_FIFO priority of this thread as the node's realtime_priority "
                         "(0: normal scheduling)")
    ap.add_argument("--out", default="out/predictor_breakdown.json")
    args = ap.parse_args(argv)
    ncpu = os.cpu_count() or 1
    if args.pin_cpu is not None:
        os.sched_setaffinity(0, {args.pin_cpu})
    if args.fifo:
        from tmd_torque.ros.node_main import set_realtime_priority

        print(f"scheduling: {set_realtime_priority(args.fifo)}")
    load = None
    if args.load:
        other = (args.pin_cpu + 1) % ncpu if args.pin_cpu is not None else ncpu - 1
        load = busy_loop(other)
    try:
        r = run(args)
    finally:
        if load is not None:
            load.kill()
            load.wait()
    r["args"] = vars(args)
    print_result(r, f"load {'busy loop' if args.load else 'none added'}, pinned "
                    f"{args.pin_cpu}, SCHED_FIFO {args.fifo or 'off'}, period {args.period_ms} ms")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    from tmd_torque.atomic import atomic_write_text

    atomic_write_text(args.out, json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
