"""Gravity-estimate ramp for objects of unknown mass (paper Sec. V-D).

On the real robot the mass of an unknown object is not known. The paper starts with a small
estimate of the gravitational force and slowly increases it; at each step the torque-controlled arm
raises its lifting force accordingly, until the estimate exceeds the true weight and the object
lifts. Then the estimate is no longer increased.

With t_0 the start time, the estimate while ramping is

    F_g(t) = min(F_start + r (t - t_0), F_max),

frozen at its value when a lift is detected (state LIFTED), or at F_max if that is reached first
(state SATURATED). A lift is detected either from an explicit signal (``lifted=True``) or from the
measured lift height: h(t) >= h_lift. The estimate never exceeds F_max and never decreases while
RAMPING; ``reset`` returns to IDLE at F_start. ``skip_to`` pauses it: the time between the last
update and t does not count, so the estimate never jumps after a pause.

Detection at the measurement's time (``observe_lift_height``). A lift height h_k measured at
t_k (the measurement's own stamp, on the ramp's clock) reaches the ramp some latency after t_k,
when the ramp may already have risen further. If h_k >= h_lift the estimate freezes at its value
at the measurement's time,

    F_g = F(t_k),   F(t) linear between the ramp's updates (t_i, F_i) <= t_k <= (t_i+1, F_i+1),

(advanced first if t_k lies after the last update; clamped to the oldest update kept), so that
the frozen estimate does not depend on how long the measurement took to arrive and be processed
(message latency, a busy machine): only on the ramp's and the measurement's shared clock. It is
at most the latest estimate, by the ramp's rate times that latency. The clock must be the one
of the process that moves the object (the simulation's, ``use_sim_time``, in the simulated
suite): a ramp paced by wall time while the simulation runs slower than real time rises faster
per simulated second, and its estimate at the lift grows with the machine's load.

The ramp counts only time in which its estimate acts (``RampConfig.torques_gap_s``). F_g(t) is
the weight the hand's torques are computed for; while no torques reach the hand (the suite's
first grid not built yet, a stalled predictor) a rising estimate lifts nothing the hand holds,
and the object, lifted later, would freeze a value that grew meanwhile by the rate times that
wait. With a gap g the update at t_i advances the estimate only if torques were applied
(``note_applied``) at some t_a with t_i - t_a <= g; otherwise the interval (t_i-1, t_i] does not
count, as in ``skip_to``:

    F_g(t) = min(F_start + r T_served(t), F_max),   T_served(t) = sum of the counted intervals,

so that the estimate at the lift no longer grows with how long the first torques took.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from enum import IntEnum


class RampState(IntEnum):
    """Mirrors the STATE_* constants of tmd_torque_msgs/GravityRamp."""

    IDLE = 0
    RAMPING = 1
    LIFTED = 2
    SATURATED = 3


@dataclass(frozen=True)
class RampConfig:
    """Ramp parameters.

    Attributes:
        f_g_start_n: first estimate (N), > 0 and <= f_g_max_n.
        f_g_max_n: upper bound of the estimate (N); the paper's training data covers F_g <= 20 N.
        rate_n_per_s: ramp rate (N/s), > 0.
        lift_height_threshold_m: measured lift that counts as "lifted" (m), > 0.
        torques_gap_s: the ramp's time counts only while torques are applied, the latest at
            most this long before an update (s, > 0; module docstring); None: it counts
            always.
    """

    f_g_start_n: float = 0.5
    f_g_max_n: float = 20.0
    rate_n_per_s: float = 2.0
    lift_height_threshold_m: float = 0.005
    torques_gap_s: float | None = None

    def __post_init__(self) -> None:
        names = ("f_g_start_n", "f_g_max_n", "rate_n_per_s", "lift_height_threshold_m")
        for name in names + (("torques_gap_s",) if self.torques_gap_s is not None else ()):
            value = getattr(self, name)
            if (not isinstance(value, (int, float)) or isinstance(value, bool)
                    or not math.isfinite(value) or value <= 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.f_g_start_n > self.f_g_max_n:
            raise ValueError("f_g_start_n must not exceed f_g_max_n")


#: updates (t, F) kept for ``observe_lift_height``: 20 s of a 50 Hz ramp (a measurement older than
#: the oldest counts at the oldest)
HISTORY_LEN = 1024


class GravityRamp:
    """The ramp as a small state machine driven by explicit times (s); no clock of its own."""

    def __init__(self, config: RampConfig | None = None) -> None:
        self.config = config or RampConfig()
        self.reset()

    def reset(self, reason: str = "reset") -> None:
        """Back to IDLE at F_start; ``reason`` says why (in the ramp message)."""
        self.state = RampState.IDLE
        self.f_g_estimate_n = self.config.f_g_start_n
        self.t_start_s: float | None = None
        self.t_last_s: float | None = None
        self.lift_height_m = math.nan
        self.reason = str(reason)
        #: (t_s, F_g) at every update while RAMPING (module docstring: observe_lift_height)
        self.history: collections.deque[tuple[float, float]] = collections.deque(
            maxlen=HISTORY_LEN)
        #: the measurement time at which a lift was detected (None: not by a measurement)
        self.t_lift_s: float | None = None
        #: the latest time torques were applied for this ramp (``note_applied``; None: never)
        self.t_applied_s: float | None = None
        #: True while the ramp waits for applied torques (``RampConfig.torques_gap_s``)
        self.waiting_for_torques = False

    def start(self, t_s: float) -> None:
        """Start ramping from F_start at time t_s (s). Only from IDLE."""
        t = self._check_time(t_s)
        if self.state != RampState.IDLE:
            raise ValueError(f"ramp can only start from IDLE, state is {self.state.name}")
        self.state = RampState.RAMPING
        self.t_start_s = t
        self.t_last_s = t
        self.f_g_estimate_n = self.config.f_g_start_n
        self.reason = "started"
        self.history.clear()
        self.history.append((t, self.f_g_estimate_n))
        self.t_lift_s = None
        self.t_applied_s = None
        self.waiting_for_torques = self.config.torques_gap_s is not None

    def note_applied(self, t_s: float) -> None:
        """Torques computed from this ramp's estimate were applied to the hand at t_s (s, the
        ramp's clock): the ramp's time counts up to ``torques_gap_s`` after it (module
        docstring). Ignored unless RAMPING."""
        t = self._check_time(t_s)
        if self.state == RampState.RAMPING:
            self.t_applied_s = t if self.t_applied_s is None else max(self.t_applied_s, t)

    def served(self, t_s: float) -> bool:
        """Whether the ramp's time at t_s (s) counts: no gap configured, or torques applied
        at most ``torques_gap_s`` before t_s."""
        gap = self.config.torques_gap_s
        return gap is None or (self.t_applied_s is not None
                               and float(t_s) - self.t_applied_s <= gap)

    def update(self, t_s: float, *, lifted: bool | None = None,
               lift_height_m: float | None = None) -> float:
        """Advance to time t_s (s) and return the estimate F_g (N).

        ``lifted``: explicit lift signal, if any. ``lift_height_m``: measured lift (m) since the
        ramp started, if any (NaN or None: unknown). Time must not go backwards.
        """
        t = self._check_time(t_s)
        if lift_height_m is not None:
            h = float(lift_height_m)
            if math.isinf(h):
                raise ValueError("lift_height_m must be finite or NaN")
            self.lift_height_m = h
        if self.state != RampState.RAMPING:
            self.t_last_s = t
            return self.f_g_estimate_n
        if self.t_last_s is not None and t < self.t_last_s:
            raise ValueError(f"time went backwards: {t} < {self.t_last_s}")
        t_prev = self.t_last_s
        self.t_last_s = t
        lifted_by_height = (
            lift_height_m is not None
            and math.isfinite(self.lift_height_m)
            and self.lift_height_m >= self.config.lift_height_threshold_m
        )
        if lifted or lifted_by_height:
            self.state = RampState.LIFTED
            self.reason = "lift signal" if lifted else (
                f"lift height {self.lift_height_m * 1e3:.1f} mm >= "
                f"{self.config.lift_height_threshold_m * 1e3:.1f} mm")
            return self.f_g_estimate_n
        cfg = self.config
        if not self.served(t):  # no torques act for it: (t_prev, t] does not count
            if t_prev is not None:
                self.t_start_s += t - t_prev
            self.waiting_for_torques = True
            self.reason = (f"waiting for torques (none applied in the last "
                           f"{cfg.torques_gap_s:g} s): the estimate holds")
            self.history.append((t, self.f_g_estimate_n))
            return self.f_g_estimate_n
        if self.waiting_for_torques:
            self.waiting_for_torques = False
            self.reason = "ramping: torques applied"
        estimate = cfg.f_g_start_n + cfg.rate_n_per_s * (t - self.t_start_s)
        if estimate >= cfg.f_g_max_n:
            self.f_g_estimate_n = cfg.f_g_max_n
            self.state = RampState.SATURATED
            self.reason = f"reached f_g_max_n = {cfg.f_g_max_n} N without a lift"
        else:
            self.f_g_estimate_n = max(self.f_g_estimate_n, estimate)
        self.history.append((t, self.f_g_estimate_n))
        return self.f_g_estimate_n

    def observe_lift_height(self, t_meas_s: float, lift_height_m: float) -> bool:
        """A lift height (m) measured at t_meas_s (s, the measurement's own time on the ramp's
        clock; it may lie before the last update). While RAMPING and h >= h_lift the ramp
        freezes at its estimate at t_meas_s (module docstring) and goes to LIFTED. Returns
        True if this measurement detected the lift. NaN: unknown (ignored)."""
        t = self._check_time(t_meas_s)
        h = float(lift_height_m)
        if math.isinf(h):
            raise ValueError("lift_height_m must be finite or NaN")
        if self.state != RampState.RAMPING or math.isnan(h):
            return False
        self.lift_height_m = h
        if h < self.config.lift_height_threshold_m:
            return False
        if t > self.t_last_s:
            self.update(t)
            if self.state != RampState.RAMPING:  # saturated at t
                return False
        self.f_g_estimate_n = min(self.f_g_estimate_n, self.estimate_at(t))
        self.state = RampState.LIFTED
        self.t_lift_s = t
        self.reason = (f"lift height {h * 1e3:.1f} mm >= "
                       f"{self.config.lift_height_threshold_m * 1e3:.1f} mm")
        return True

    def estimate_at(self, t_s: float) -> float:
        """F(t) (N) of the current ramp at a past time t_s: linear between the kept updates,
        clamped to the oldest and the latest (module docstring)."""
        t = self._check_time(t_s)
        points = self.history
        if not points:
            return self.f_g_estimate_n
        if t <= points[0][0]:
            return points[0][1]
        if t >= points[-1][0]:
            return points[-1][1]
        # the last update at or before t (bisection over the deque's time order)
        lo, hi = 0, len(points) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if points[mid][0] <= t:
                lo = mid
            else:
                hi = mid
        (t0, f0), (t1, f1) = points[lo], points[hi]
        return f0 if t1 <= t0 else f0 + (f1 - f0) * (t - t0) / (t1 - t0)

    def skip_to(self, t_s: float) -> None:
        """Move the ramp's clock to t_s (s) without ramping: the time since the last update
        does not count. A RAMPING estimate continues from its value at the last update (t_0
        moves by the gap), as if the ramp had been paused (impedance_setpoint while inactive);
        the other states hold anyway. Time must not go backwards."""
        t = self._check_time(t_s)
        if self.t_last_s is not None and t < self.t_last_s:
            raise ValueError(f"time went backwards: {t} < {self.t_last_s}")
        if self.state == RampState.RAMPING and self.t_last_s is not None:
            self.t_start_s += t - self.t_last_s
            self.history.append((t, self.f_g_estimate_n))  # flat over the pause
        self.t_last_s = t

    @staticmethod
    def _check_time(t_s: float) -> float:
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {t_s!r}")
        return t
