"""The one ``main()`` of every tmd_torque node (the Jazzy demo_nodes_py pattern), and the guards
that keep every callback of a node from killing it.

A node process never outlives the process that started it: on Linux ``run_node`` asks the kernel
for SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``); rclpy handles SIGTERM like Ctrl-C
(a clean shutdown: ``close()``, ``destroy_node``, ``rclpy.try_shutdown``). So a bring-up killed
with kill -9 leaves no orphaned node driving the hand. ``TMD_NO_PDEATHSIG=1`` turns it off for a
node meant to outlive its starter.

Memory: before ``rclpy.init`` the process is pointed at the project's Fast DDS
profile (``fastdds_profiles.xml`` beside this module: history memory DYNAMIC, so that the buffer
of a received sample is freed once taken, instead of rmw_fastrtps's default that keeps each
history's largest buffer: a rejected 400 MB request otherwise stays in the predictor's memory),
unless the user set a Fast DDS profile or ``RMW_FASTRTPS_USE_QOS_FROM_XML`` of their own, runs
another RMW, or sets ``TMD_DDS_PROFILES=0`` (``use_project_dds_profiles``).
"""

from __future__ import annotations

import ctypes
import functools
import inspect
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

RCLError = _rclpy.RCLError

PR_SET_PDEATHSIG = 1


#: the project's Fast DDS profile (module docstring)
DDS_PROFILES_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fastdds_profiles.xml")
_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                 "RMW_FASTRTPS_USE_QOS_FROM_XML")


def use_project_dds_profiles(environ=None) -> bool:
    """Point this process's Fast DDS at ``DDS_PROFILES_FILE`` (module docstring) by setting
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``RMW_FASTRTPS_USE_QOS_FROM_XML=1`` in ``environ``
    (default ``os.environ``; read when rclpy.init creates the participant). Leaves everything
    as it is, and returns False, where the user chose: a profile variable already set, an RMW
    other than rmw_fastrtps, ``TMD_DDS_PROFILES=0``, or the file missing."""
    env = os.environ if environ is None else environ
    rmw = env.get("RMW_IMPLEMENTATION", "") or "rmw_fastrtps_cpp"
    if (env.get("TMD_DDS_PROFILES") == "0" or not rmw.startswith("rmw_fastrtps")
            or any(k in env for k in _PROFILE_VARS)):
        return False
    if not os.path.isfile(DDS_PROFILES_FILE):  # a broken install: say so, run without it
        print(f"tmd_torque: warning: {DDS_PROFILES_FILE} is missing: Fast DDS keeps its default "
              "history memory (large rejected messages stay in memory)", file=sys.stderr)
        return False
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = DDS_PROFILES_FILE
    env["RMW_FASTRTPS_USE_QOS_FROM_XML"] = "1"
    return True


#: set by ``bringup`` for the nodes it starts: its pid (the parent the node must die with)
PARENT_PID_ENV = "TMD_PARENT_PID"


def die_with_parent(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux
    ``prctl(PR_SET_PDEATHSIG)``). Returns whether it was set."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def parent_gone() -> bool:
    """True if the parent named by ``TMD_PARENT_PID`` is no longer this process's parent (it
    died before ``die_with_parent`` was armed: the signal will never come)."""
    expected = os.environ.get(PARENT_PID_ENV, "")
    return expected.isdigit() and os.getppid() != int(expected)


def set_realtime_priority(priority: int) -> str:
    """Run the calling thread (a node's executor thread; threads it starts later inherit it)
    under SCHED_FIFO at ``priority`` (1-99), as ros2_control's controller manager does for its
    control loop (realtime_tools.configure_sched_fifo); 0 leaves the scheduling as it is.
    Returns what happened, for the node's log: without the right (root, CAP_SYS_NICE or an
    rtprio limit) the node keeps the normal scheduler and says so; never raises for that.

    Why: on a shared 2-core machine the predictor's compute time per message is set by
    preemption (p99 5-10 ms in the running suite at p50 0.5-0.7 ms); under SCHED_FIFO 50 it
    was 1.2 ms p99 (docs/EVALUATION.md, "Latency")."""
    if priority == 0:
        return "normal scheduling (realtime_priority 0)"
    if not 1 <= priority <= 99:
        raise ValueError(f"realtime_priority must be 0 (off) or in 1..99, got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        return (f"could not switch to SCHED_FIFO {priority} ({err}): normal scheduling (grant "
                "CAP_SYS_NICE or an rtprio limit, e.g. /etc/security/limits.d)")
    return f"SCHED_FIFO priority {priority}"


class ThrottledLog:
    """Rate-limited warnings per key, checked before anything is formatted or handed to rclpy.

    rclpy's ``throttle_duration_sec`` finds its caller with ``inspect`` on every call (about
    0.4 ms here), which is what a flood of rejected messages costs most; this check is a dict
    lookup and a clock read. ``text`` may be a callable, called only when the line is logged.
    Suppressed lines are counted and the count is appended to the next line of that key."""

    def __init__(self, logger, period_s: float = 1.0) -> None:
        self._logger, self._period_s = logger, float(period_s)
        self._next_s: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, key: str, text) -> bool:
        """Log ``text`` for ``key`` unless one was logged less than ``period_s`` ago; returns
        whether it was logged."""
        now = time.monotonic()
        if now < self._next_s.get(key, 0.0):
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        self._next_s[key] = now + self._period_s
        line = text() if callable(text) else str(text)
        n = self._suppressed.pop(key, 0)
        self._logger.warning(f"{line} ({n} more like it suppressed)" if n else line)
        return True


#: most messages one subscription callback takes in a batch (``subscribe_draining``)
DRAIN_MAX = 100


def subscribe_draining(node, msg_type, topic: str, handler, qos, max_batch: int = DRAIN_MAX,
                       with_info: bool = False, **kwargs):
    """``node.create_subscription`` whose callback hands ``handler`` the message the executor
    took and then every message already waiting in the subscription's queue (up to
    ``max_batch``), taken directly from the rmw without a round trip through the executor.

    Each executor dispatch costs rclpy a wait-set rebuild and a task (a few hundred
    microseconds here, more than deserialising and rejecting an invalid message); under a
    flood of invalid messages that overhead, not the checks, is what starves the valid inputs.
    Messages are handled one by one, in arrival order, exactly as separate callbacks would
    (``handler`` should be ``guarded``); ``with_info``: ``handler(msg, info)`` with each
    message's rmw info (a dict: ``received_timestamp`` and so on), as rclpy hands a callback
    that takes two arguments."""
    holder = []

    def drain():
        sub = holder[0]
        for _ in range(max_batch):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            handler(*taken) if with_info else handler(taken[0])

    def callback(msg):
        handler(msg)
        drain()

    def callback_with_info(msg, info):
        handler(msg, info)
        drain()

    holder.append(node.create_subscription(
        msg_type, topic, callback_with_info if with_info else callback, qos, **kwargs))
    return holder[0]


def _count_internal_error(node, where: str, err: BaseException) -> str:
    text = f"{where}: unexpected {type(err).__name__}: {err}"
    if not _context_ok(node):
        # the node is stopping (a signal's shutdown of the context while a callback ran: its
        # publish raised "context is invalid"): the end of the process, no internal error
        return text
    counter = getattr(node, "rejections", None)
    if counter is not None:
        counter["internal_error"] += 1
    node.get_logger().error(text, throttle_duration_sec=1.0)
    return text


def _context_ok(node) -> bool:
    try:
        return bool(node.context.ok())
    except Exception:  # a node without a context: treat as up  # noqa: BLE001
        return True


def guarded(method):
    """Decorator for subscription and timer callbacks (methods): any exception is logged
    (throttled), counted in ``self.rejections['internal_error']`` if the node has that counter,
    and swallowed, so that the executor keeps spinning."""
    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except Exception as err:  # a callback never kills the node
            _count_internal_error(self, method.__name__, err)
            return None
    return wrapper


def guarded_service(method):
    """Decorator for service callbacks ``(self, request, response)``, plain or ``async``: any
    exception becomes ``success = false`` with the reason in ``message`` (the service types of
    this package and std_srvs/Trigger have both fields), and the node keeps serving."""
    def fail(self, response, err):
        text = _count_internal_error(self, method.__name__, err)
        response.success = False
        response.message = f"internal error: {text}"
        return response

    if inspect.iscoroutinefunction(method):
        @functools.wraps(method)
        async def async_wrapper(self, request, response):
            try:
                return await method(self, request, response)
            except Exception as err:  # a handler always answers
                return fail(self, response, err)
        return async_wrapper

    @functools.wraps(method)
    def wrapper(self, request, response):
        try:
            return method(self, request, response)
        except Exception as err:  # a handler always answers
            return fail(self, response, err)
    return wrapper


#: what a node's constructor raises for a configuration it cannot run with (``run_node`` prints
#: it as one line and exits with status 2)
CONFIGURATION_ERRORS = (ValueError, FileNotFoundError, NotADirectoryError, FileExistsError,
                        PermissionError)


def _executable() -> str:
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "tmd_torque"


class _StopSignals:
    """Python's SIGINT handler for a node process, noting in ``received`` that the signal came.

    Until ``rclpy_handles`` is set (after ``rclpy.init``) it raises KeyboardInterrupt, as
    ``signal.default_int_handler`` (an import or a start then ends at once). From then on
    rclpy's handler, which runs first and chains to this one, shuts the context down and the
    spin ends by itself, so this one raises nothing: a KeyboardInterrupt raised at an
    arbitrary point of the main thread lands inside library code and prints a traceback on a
    clean stop (inside take_message's conversion of a message it became pybind11's
    "Unable to convert call argument" RuntimeError; inside a numba compilation, an
    "Exception ignored ... KeyboardInterrupt" traceback). SIGTERM keeps its default action
    until rclpy's handler takes it over at init (a parent-death signal before that still ends
    the process)."""

    def __init__(self) -> None:
        self.received = False
        self.rclpy_handles = False
        signal.signal(signal.SIGINT, self._on_sigint)

    def _on_sigint(self, signum, frame):
        self.received = True
        if not self.rclpy_handles:
            raise KeyboardInterrupt


def _context_goes_down(timeout_s: float = 1.0) -> bool:
    """Whether rclpy's context is down within ``timeout_s`` (rclpy's signal handler shuts it
    down from another thread, a moment after the signal)."""
    deadline = time.monotonic() + timeout_s
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not rclpy.ok()


def run_node(node_class, args=None) -> None:
    """rclpy.init, construct ``node_class()``, spin until Ctrl-C, SIGTERM or an external
    shutdown, then ``node.close()`` if the node has one (e.g. to finish a file),
    ``destroy_node`` and ``rclpy.try_shutdown``. A node whose constructor raises a
    configuration error (``CONFIGURATION_ERRORS``: a bad parameter, a missing file) ends the
    process with status 2 and the error as one line on stderr (``<executable>: error: ...``),
    no traceback; any other error ends it with its traceback. The process dies with its
    parent (module docstring)."""
    if os.environ.get("TMD_NO_PDEATHSIG") != "1":
        die_with_parent()
        if parent_gone():
            return  # the bring-up died while this process started: nobody to run for
    # A process started in the background by a non-interactive shell inherits SIGINT ignored;
    # install a Python handler so that rclpy's (installed by init, for SIGINT and SIGTERM)
    # chains to it and Ctrl-C / SIGINT always stops the node (``_StopSignals``).
    stop_signals = _StopSignals()
    use_project_dds_profiles()
    rclpy.init(args=args)
    stop_signals.rclpy_handles = True  # rclpy's SIGINT/SIGTERM handlers are installed now
    node = None
    try:
        try:
            node = node_class()
        except CONFIGURATION_ERRORS as err:
            # a configuration error (a bad parameter, a missing file): one line, no traceback
            print(f"{_executable()}: error: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        if rclpy.ok():  # a stop signal during the construction: nothing to spin
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # a stop signal landing in the executor: rclpy's handler shuts the context down from
        # another thread, which reads as "context is not valid" (RCLError) as the executor
        # builds its wait set, as pybind11's plain RuntimeError "Unable to convert call
        # argument" as it takes a message, and, landing between the check above and
        # rclpy.spin's start, as an AttributeError or TypeError on the global executor or
        # context handle the shutdown set to None: the type depends on where it lands, so the
        # state decides. The clean stop once a SIGINT came or the context is down (a
        # SIGTERM's shutdown, let finish for a moment); otherwise an error.
        if not stop_signals.received and not _context_goes_down():
            raise
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:
            # rclpy's signal handler shut the context down between try_shutdown's check and
            # its call ("rcl_shutdown already called"): the context is down, as wanted
            pass
