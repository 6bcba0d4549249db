"""Gravity-estimate ramp for objects of unknown mass (paper Sec. V-D).

On the real robot the mass of an unknown object is not known. The paper starts with a small
estimate of the gravitational force and slowly increases it; at each step the torque-controlled arm
raises its lifting force accordingly, until the estimate exceeds the true weight and the object
lifts. Then the estimate is no longer increased.

With t_0 the start time, the estimate while ramping is

    F_g(t) = min(F_start + r (t - t_0), F_max),

frozen at its value when a lift is detected (state LIFTED), or at F_max if that is reached first
(state SATURATED). A lift is detected either from an explicit signal (``lifted=True``) or from the
measured lift height: h(t) >= h_lift. The estimate never exceeds F_max and never decreases while a
ramp is active; ``reset`` returns to IDLE at F_start. ``skip_to`` pauses it: the time between
the last update and t does not count, so the estimate never jumps after a pause.
"""

from __future__ import annotations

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
    """

    f_g_start_n: float = 0.5
    f_g_max_n: float = 20.0
    rate_n_per_s: float = 2.0
    lift_height_threshold_m: float = 0.005

    def __post_init__(self) -> None:
        for name in ("f_g_start_n", "f_g_max_n", "rate_n_per_s", "lift_height_threshold_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.f_g_start_n > self.f_g_max_n:
            raise ValueError("f_g_start_n must not exceed f_g_max_n")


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
        estimate = cfg.f_g_start_n + cfg.rate_n_per_s * (t - self.t_start_s)
        if estimate >= cfg.f_g_max_n:
            self.f_g_estimate_n = cfg.f_g_max_n
            self.state = RampState.SATURATED
            self.reason = f"reached f_g_max_n = {cfg.f_g_max_n} N without a lift"
        else:
            self.f_g_estimate_n = max(self.f_g_estimate_n, estimate)
        return self.f_g_estimate_n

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
        self.t_last_s = t

    @staticmethod
    def _check_time(t_s: float) -> float:
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {t_s!r}")
        return t
