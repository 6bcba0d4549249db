"""bringup: start the tmd_torque node suite as separate processes with their configuration.

The PyPI-wheel install has no `ros2 launch`; this does what the launch file does: each node of
``tmd_torque.ros.suite.SUITE`` is found the way `ros2 run` finds it (ament index prefix +
``lib/tmd_torque/<exe>``) and started with ``--ros-args --params-file share/tmd_torque/config/..``.
Output lines are prefixed with the node name. Ctrl-C, SIGINT or SIGTERM (however bringup was
started: in the foreground, in the background of a shell, under a supervisor) or ``--duration``
stops all nodes: SIGINT, then SIGTERM, then SIGKILL for any that do not exit in time; bringup
exits 0 after a stop by signal. The nodes never outlive bringup: each arms a parent-death signal
(``node_main.run_node``), so even after kill -9 of bringup they shut down.

Managed nodes. impedance_setpoint and torque_predictor are lifecycle nodes
(``tmd_torque.ros.lifecycle``; ``suite.MANAGED_NODES``) and bringup is their lifecycle manager:
it starts them with ``autostart:=false`` (unconfigured), waits for every node of the suite, then
configures each managed node and then activates each over the standard ``/<node>/change_state``
service (lifecycle_msgs/srv/ChangeState), checking every resulting state with
``/<node>/get_state``. A transition that fails ends bringup with status 1 and a line naming the
node and the state it is in (``bringup: torque_predictor: configure failed (the node is
unconfigured, not inactive); its log says why``), after stopping the suite. "suite up" is
printed once all managed nodes are active and the plain nodes serve: a node is in the graph as
soon as its rclpy Node exists, before its constructor has built the scenario (sim_bridge) or
compiled its kernels (voxelizer: tens of seconds on a cold numba cache under load), so bringup
waits until each publishes its ``suite.READY_PUBLISHERS`` topic (made after that work); a
demo started before would wait on a suite without a grid. When it stops (signal,
``--duration``, the demo's end) it first deactivates the managed nodes that are active,
impedance_setpoint first (the hand then holds its last set-point, sim_bridge's watchdog), and
then stops the processes.

Dead nodes. No node is restarted (the declared policy: a dead control node, or a recorder whose
bag would lose the rest of the episode, needs the operator). A node or the recorder that exits
while the suite runs, the demo included, is reported at once on stderr (``bringup: recorder
exited with -9 while the suite ran; no restart (policy)``, ``DeathWatch``), and bringup then
exits with status 1 (after the demo, or at once without it), never 0.

    bringup                     # run the suite until Ctrl-C
    bringup --demo              # start the suite, run the grasp-and-lift demo against it, stop
    bringup --demo --record out/episode   # ... and record the episode (a rosbag2 bag)
    bringup --namespace left --frame-prefix left/ --ros-args --log-level warn

Clock. The suite's hand is the simulation, so by default the suite runs on the simulation's
clock, the ROS way (as with Gazebo): sim_bridge publishes ``/clock`` (``publish_clock:=true``)
and stamps with it, and every other node of the suite runs on it (``use_sim_time:=true``): the
gravity ramp, the watchdogs and the input ages advance with simulated time, so a simulation that
runs slower than real time on a busy machine slows them alike (a ramp paced by wall time would
outrun the lift there). ``--wall-clock`` runs every node on its system clock instead. With
``--namespace NS`` the suite's clock is ``/NS/clock`` (``-r /clock:=/NS/clock`` for each of its
nodes): two hands' simulations in one graph do not share one clock. The
recorder keeps the system clock for its receive times (``ros2 bag record``'s default); the
messages' own stamps are the simulation's.

Several hands in one graph. ``--namespace NS`` starts every node (and the demo, the recorder and
bringup's own node) in ``/NS``: the suite's topics and services are ``/NS/...``; ``/tf``,
``/tf_static`` and ``/diagnostics`` stay global, as tf2 and the diagnostic aggregator expect.
``--frame-prefix P`` (REP 105 style, e.g. ``left/``) names the hand's frames ``P<link>`` in tf
and in robot_description (state_publisher's ``frame_prefix``) and sets every node's
``hand_frame`` and ``object_frame`` to ``Ppalm`` and ``Pobject``; ``world_frame`` stays the
common fixed frame. Everything after ``--ros-args`` is passed to every node; a ``-p`` there (and
every parameter bringup sets itself) is written to a parameter file given last under
``/**/<node>``, so it overrides the configuration files in any namespace (a plain ``-p`` would
lose to the node's own file, and a node-qualified ``-p node:name`` reaches only ``/node``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from tmd_torque.ros.node_main import PARENT_PID_ENV, RCLError
from tmd_torque.ros.suite import (
    MANAGED_NODES,
    PREFIXED_FRAMES,
    READY_PUBLISHERS,
    SHARED_CONFIG,
    SUITE,
    node_section,
)

PACKAGE = "tmd_torque"


def executable_path(exe: str) -> str:
    """Path of a node executable as `ros2 run tmd_torque <exe>` resolves it."""
    path = os.path.join(get_package_prefix(PACKAGE), "lib", PACKAGE, exe)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"executable {exe!r} not found at {path} (is the package built?)")
    return path


def config_path(config: str) -> str:
    path = os.path.join(get_package_share_directory(PACKAGE), "config", config)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"config {config!r} not found at {path}")
    return path


def _pump(name: str, stream) -> None:
    for line in iter(stream.readline, ""):
        sys.stdout.write(f"[{name}] {line}")
        sys.stdout.flush()


class Suite:
    """The running node processes."""

    def __init__(self, nodes=SUITE, extra_args: dict[str, list[str]] | None = None, *,
                 namespace: str = "") -> None:
        """Start ``nodes`` ((executable, config file or None)) in ``namespace`` (empty: the root
        one); ``extra_args[exe]`` are ROS arguments for that node: its ``-p name:=value`` go to
        its override file (``override_params_file``), the others after ``--ros-args``."""
        self.procs: dict[str, subprocess.Popen] = {}
        self.namespace = check_namespace(namespace)
        self._tmp = tempfile.mkdtemp(prefix="tmd_bringup_")
        try:
            self._start(nodes, extra_args)
        except BaseException:  # a failed start or a signal midway: stop what runs already
            self.stop()
            raise

    def _start(self, nodes, extra_args) -> None:
        for exe, config in nodes:
            cmd = [executable_path(exe), "--ros-args", "--params-file", config_path(SHARED_CONFIG)]
            if config is not None:
                cmd += ["--params-file", config_path(config)]
            params, rest = split_params((extra_args or {}).get(exe, []))
            if params:
                cmd += ["--params-file", override_params_file(self._tmp, exe, params)]
            if self.namespace:
                cmd += ["-r", f"__ns:={self.namespace}"]
            cmd += rest
            env = {**os.environ, PARENT_PID_ENV: str(os.getpid())}
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, bufsize=1, env=env)
            threading.Thread(target=_pump, args=(exe, proc.stdout), daemon=True).start()
            self.procs[exe] = proc

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, timeout_s: float = 5.0) -> None:
        stop_processes(self.procs.values(), timeout_s)
        shutil.rmtree(self._tmp, ignore_errors=True)


class DeathWatch:
    """Reports every process of ``procs`` ({name: Popen}) that exits while the watch runs: one
    line on stderr (polled every ``period_s``; reported ``grace_s`` after it was seen dead, so
    that the nodes' own end on a Ctrl-C, which reaches the whole process group, is not
    reported as a death when bringup stops), and in ``died`` ({name: exit code}). ``stop()``
    before stopping the processes on purpose."""

    def __init__(self, procs: dict[str, subprocess.Popen], period_s: float = 0.2,
                 grace_s: float = 1.0) -> None:
        self.procs, self.period_s, self.grace_s = procs, float(period_s), float(grace_s)
        self.died: dict[str, int] = {}
        self._seen: dict[str, float] = {}  # name -> when it was first seen dead
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="death-watch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.poll()
            self._stop.wait(self.period_s)

    def poll(self, grace_s: float | None = None) -> dict[str, int]:
        """Look now (report what has been dead for ``grace_s``, default the watch's); returns
        the processes reported dead so far."""
        grace = self.grace_s if grace_s is None else grace_s
        now = time.monotonic()
        with self._lock:
            for name, proc in list(self.procs.items()):
                rc = proc.poll()
                if rc is None or name in self.died:
                    continue
                t_seen = self._seen.setdefault(name, now)
                if now - t_seen >= grace:
                    self.died[name] = rc
                    print(f"bringup: {name} exited with {rc} while the suite ran; no restart "
                          "(policy): bringup will exit 1", file=sys.stderr, flush=True)
            return dict(self.died)

    def stop(self, by_signal: bool = False) -> dict[str, int]:
        """End the watch (the suite is being stopped): report every process dead by now
        (``by_signal``: only those reported already, the rest ended with the signal); returns
        ``died``."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        return self.died.copy() if by_signal else self.poll(grace_s=0.0)


def sim_clock_args(exe: str, namespace: str = "") -> list[str]:
    """The ROS arguments that put the suite's node ``exe`` on the simulation's clock (module
    docstring): sim_bridge publishes /clock, every other node runs on it; in a namespace the
    clock is ``<namespace>/clock`` (each hand's suite on its own simulation's clock)."""
    args = ["-p", "publish_clock:=true" if exe == "sim_bridge" else "use_sim_time:=true"]
    ns = check_namespace(namespace)
    return args + (["-r", f"/clock:={ns}/clock"] if ns else [])


def check_namespace(namespace: str) -> str:
    """``left`` or ``/left`` -> ``/left``; empty stays empty (the root namespace). ValueError
    for what rcl would refuse (segments of letters, digits and ``_``, not starting with a
    digit)."""
    import re

    ns = namespace.strip("/")
    if ns and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*", ns):
        raise ValueError(f"namespace {namespace!r}: use name segments of letters, digits and _ "
                         f"separated by /, e.g. left or robots/left")
    return f"/{ns}" if ns else ""


def split_params(args: list[str]) -> tuple[dict[str, object], list[str]]:
    """ROS arguments -> (the ``-p name:=value`` overrides, as YAML values the way rcl reads
    them; the other arguments, unchanged). A node-qualified ``-p other:name:=value`` stays
    with the other arguments."""
    import yaml

    params: dict[str, object] = {}
    rest, i = [], 0
    while i < len(args):
        a = args[i]
        if a in ("-p", "--param") and i + 1 < len(args) and ":=" in args[i + 1] and \
                ":" not in args[i + 1].split(":=", 1)[0]:
            name, value = args[i + 1].split(":=", 1)
            params[name] = yaml.safe_load(value) if value else ""
            i += 2
            continue
        rest.append(a)
        i += 1
    return params, rest


def override_params_file(folder: str, node_name: str, params: dict[str, object]) -> str:
    """Write ``params`` as a parameter file with one section, ``/**/<node_name>`` (the node in
    any namespace), and return its path. Given after the configuration files, its values win:
    rcl applies a node's own section after ``/**`` (config/shared.yaml), and a later file's
    value over an earlier one's (a plain ``-p`` would join ``/**`` and lose to the node's file:
    measured with ``ramp.f_g_start_n``)."""
    import yaml

    path = os.path.join(folder, f"{node_name}.overrides.yaml")
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump({node_section(node_name): {"ros__parameters": params}}, f)
    return path


def stop_processes(procs, timeout_s: float = 5.0) -> None:
    """SIGINT every running process (a clean node shutdown); SIGTERM those still running after
    ``timeout_s``, SIGKILL those still running 2 s later; reap them all."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class Stopped(Exception):
    """Raised in the main thread by SIGINT/SIGTERM (``install_stop_signals``)."""


def install_stop_signals() -> None:
    """SIGINT and SIGTERM raise ``Stopped`` in the main thread, also when SIGINT was inherited
    as ignored (a process started in the background of a non-interactive shell)."""
    def on_signal(signum, frame):
        raise Stopped(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)


def wait_for_nodes(names, timeout_s: float = 30.0) -> list[str]:
    """Block until every node in ``names`` is visible in the ROS graph; returns the missing ones."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # bringup handles the signals
    node = rclpy.create_node("tmd_bringup_probe")
    try:
        deadline = time.monotonic() + timeout_s
        missing = list(names)
        while time.monotonic() < deadline:
            present = set(node.get_node_names())
            missing = [n for n in names if n not in present]
            if not missing:
                break
            rclpy.spin_once(node, timeout_sec=0.2)
        return missing
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class Manager:
    """bringup's own rclpy node (``tmd_bringup``) in a private context, with its executor: it
    waits for the suite's nodes and drives the managed ones (``lifecycle.LifecycleClient``).
    A private context, so that the demo run in this process can init and shut down the
    default one; no rclpy signal handlers (bringup handles the signals)."""

    def __init__(self, namespace: str = "") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from tmd_torque.ros.lifecycle import LifecycleClient

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        # in the suite's namespace: the lifecycle services are <node>/change_state relative to it
        self.namespace = namespace
        self.node = rclpy.create_node("tmd_bringup", context=self.context,
                                      namespace=namespace or None)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lifecycle = LifecycleClient(
            self.node, lambda future, timeout_s: self.executor.spin_until_future_complete(
                future, timeout_sec=timeout_s))

    def wait_for_nodes(self, names, timeout_s: float = 30.0) -> list[str]:
        """Block until every node in ``names`` is in the ROS graph in this namespace; returns
        the missing ones."""
        deadline = time.monotonic() + timeout_s
        missing = list(names)
        ns = self.namespace or "/"
        while time.monotonic() < deadline:
            present = {n for n, n_ns in self.node.get_node_names_and_namespaces() if n_ns == ns}
            missing = [n for n in names if n not in present]
            if not missing:
                break
            self.executor.spin_once(timeout_sec=0.2)
        return missing

    def wait_for_ready(self, ready: dict[str, str], timeout_s: float,
                       say=lambda line: None) -> list[str]:
        """Block until every node in ``ready`` (node -> topic, ``suite.READY_PUBLISHERS``)
        publishes its topic (relative names in this namespace); returns the nodes still not
        ready. Says once which nodes it waits for."""
        ns = self.namespace or "/"
        prefix = "" if ns == "/" else ns

        def full(topic: str) -> str:
            return topic if topic.startswith("/") else f"{prefix}/{topic}"

        def missing_now() -> list[str]:
            out = []
            for node_name, topic in ready.items():
                try:
                    names = {n for n, _ in self.node.get_publisher_names_and_types_by_node(
                        node_name, ns)}
                except Exception:  # noqa: BLE001  # the node is not (or no longer) in the graph
                    names = set()
                if full(topic) not in names:
                    out.append(node_name)
            return out

        deadline = time.monotonic() + timeout_s
        missing = missing_now()
        if missing:
            say(f"waiting for {', '.join(missing)} to serve (its publisher of "
                f"{', '.join(ready[n] for n in missing)})")
        while missing and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.2)
            missing = missing_now()
        return missing

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        try:
            rclpy.try_shutdown(context=self.context)
        except RCLError:
            # a signal's shutdown (an rclpy handler installed in this process shuts down every
            # context) between try_shutdown's check and its call: the context is down, as wanted
            pass


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bringup", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.0,
                        help="stop after this many seconds (0: run until Ctrl-C)")
    parser.add_argument("--demo", action="store_true",
                        help="run the grasp-and-lift demo (grasp_lift_demo) against the suite")
    parser.add_argument("--record", default="",
                        help="also record the episode topics to this rosbag2 bag directory "
                             "(MCAP storage; recorder)")
    parser.add_argument("--demo-args", default="",
                        help="extra arguments for grasp_lift_demo, e.g. '--index 2'")
    parser.add_argument("--predictor", default="",
                        help="torque_predictor's predictor (overrides its config), e.g. network")
    parser.add_argument("--namespace", default="",
                        help="start the suite in this namespace, e.g. left (topics /left/...)")
    parser.add_argument("--frame-prefix", default="",
                        help="prefix of the hand's tf frames and URDF links, e.g. left/")
    parser.add_argument("--wall-clock", action="store_true",
                        help="run every node on its system clock (default: the simulation's "
                             "/clock, use_sim_time; module docstring)")
    parser.add_argument("--wait-s", type=float, default=30.0,
                        help="how long to wait for every node to appear in the graph (s); "
                             "each lifecycle transition may take this long too, at least 60 s")
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []  # everything after --ros-args goes to every node (module docstring)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i + 1:]
    args = parser.parse_args(argv)
    try:
        from tmd_torque.hand.urdf import check_frame_prefix

        namespace = check_namespace(args.namespace)
        check_frame_prefix(args.frame_prefix)
    except ValueError as err:
        print(f"bringup: {err}", file=sys.stderr)
        return 2
    install_stop_signals()

    nodes = list(SUITE)
    if args.record:
        nodes.append(("recorder", None))
    extra: dict[str, list[str]] = {exe: list(ros_args) for exe, _ in nodes}
    # the managed nodes wait unconfigured: bringup drives their transitions (module docstring)
    for name in MANAGED_NODES:
        extra[name] += ["-p", "autostart:=false"]
    if not args.wall_clock:  # the simulation's clock (module docstring)
        for exe, _ in SUITE:
            extra[exe] += sim_clock_args(exe, namespace)
    if args.predictor:
        extra["torque_predictor"] += ["-p", f"predictor:={args.predictor}"]
    if args.record:
        extra["recorder"] += ["-p", f"output:={os.path.abspath(args.record)}"]
    if args.frame_prefix:
        import yaml

        with open(config_path(SHARED_CONFIG)) as f:
            shared = yaml.safe_load(f)["/**"]["ros__parameters"]
        for exe, _ in nodes:
            extra[exe] += [a for frame in PREFIXED_FRAMES
                           for a in ("-p", f"{frame}:={args.frame_prefix}{shared[frame]}")]
        extra["state_publisher"] += ["-p", f"frame_prefix:={args.frame_prefix}"]
    status = 0
    suite = None
    manager = None
    watch = None
    signalled = False
    try:
        suite = Suite(nodes, extra, namespace=namespace)
        watch = DeathWatch(suite.procs)
        manager = Manager(namespace)
        missing = manager.wait_for_nodes([exe for exe, _ in nodes], timeout_s=args.wait_s)
        if missing:
            print(f"bringup: nodes did not come up: {missing}; exited: {suite.dead()}",
                  file=sys.stderr)
            return 1
        from tmd_torque.ros.lifecycle import LifecycleError

        try:
            states = manager.lifecycle.bring_up(
                MANAGED_NODES, timeout_s=max(60.0, args.wait_s),
                say=lambda line: print(f"bringup: {line}", flush=True))
        except LifecycleError as err:
            print(f"bringup: {err}; exited: {suite.dead()}", file=sys.stderr, flush=True)
            return 1
        # the plain nodes are in the graph before their constructors finish (suite.py)
        plain = {n: t for n, t in READY_PUBLISHERS.items() if n in suite.procs}
        unready = manager.wait_for_ready(plain, timeout_s=max(60.0, args.wait_s),
                                         say=lambda line: print(f"bringup: {line}", flush=True))
        if unready:
            print(f"bringup: nodes do not serve: {unready} (no publisher of "
                  f"{', '.join(plain[n] for n in unready)}); exited: {suite.dead()}",
                  file=sys.stderr, flush=True)
            return 1
        print(f"bringup: suite up: {', '.join(suite.procs)} "
              f"({', '.join(f'{n} {s}' for n, s in states.items())})", flush=True)
        if args.demo:
            import shlex

            from tmd_torque.ros import grasp_lift_demo

            demo_args = shlex.split(args.demo_args)
            if namespace:
                demo_args += ["--ros-args", "-r", f"__ns:={namespace}"]
            # bringup handles the signals: without rclpy's handlers in the demo, a Ctrl-C
            # leaves this manager's context up to deactivate the managed nodes (init_ros)
            status = grasp_lift_demo.main(demo_args, signal_handlers=False)
            if watch.poll(grace_s=0.0):
                print(f"bringup: the demo ran with dead processes: {watch.died}",
                      file=sys.stderr, flush=True)
                status = 1
        else:
            t_end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
            while time.monotonic() < t_end:
                if suite.dead():
                    print(f"bringup: node exited: {suite.dead()}", file=sys.stderr)
                    return 1
                time.sleep(0.2)
    except (KeyboardInterrupt, Stopped) as why:
        signalled = True
        print(f"bringup: stopping the suite ({why or 'SIGINT'})", file=sys.stderr, flush=True)
    finally:
        # a second signal while stopping must not leave nodes behind
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if watch is not None and watch.stop(by_signal=signalled) and status == 0:
            status = 1  # a process died before the stop (reported when it did)
        if manager is not None:
            _wind_down(manager, suite)
            manager.close()
        if suite is not None:
            suite.stop()
    return status


def _wind_down(manager: Manager, suite: Suite | None) -> None:
    """Deactivate the managed nodes that still run and are active, the set-point node first
    (best effort: bringup stops the processes next anyway); say what happened."""
    if suite is None:
        return
    running = [n for n in reversed(MANAGED_NODES)
               if n in suite.procs and suite.procs[n].poll() is None]
    try:
        states = manager.lifecycle.wind_down(running, timeout_s=3.0)
    except Exception as err:  # the context is gone (a signal in the demo's rclpy): stop anyway
        states = {"all": f"{type(err).__name__}: {err}"}
    if states:
        print(f"bringup: before stopping: {', '.join(f'{n} {s}' for n, s in states.items())}",
              flush=True)


if __name__ == "__main__":
    sys.exit(main())
