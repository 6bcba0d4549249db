"""Real-time pacing of a fixed-period simulation driven by a wall-clock timer.

The simulation advances in whole control periods T. At each tick, with the anchor (wall time
w_0, periods n_0) set when pacing (re)starts and n periods stepped so far, the periods due are

    n_due = floor(n_0 + rtf (w - w_0) / T - n + 1e-9)                         (pacing)

(rtf: sim seconds per wall second). If n_due exceeds the backlog limit
L = max(1, round(max_lag_s / T)), only L are stepped, the rest is dropped (an *overrun*) and
the anchor moves to (w, n + L), so sim time never tries to catch up more than ``max_lag_s``.
rtf = 0 means as fast as possible: ``fixed_periods`` per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Pacer:
    """The pacing rule of the module docstring; times are wall seconds (a monotonic clock)."""

    period_s: float
    real_time_factor: float
    max_lag_s: float
    #: periods per tick when real_time_factor is 0
    fixed_periods: int = 1
    anchor_wall_s: float = 0.0
    anchor_periods: int = 0
    overruns: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f"period_s must be finite and > 0, got {self.period_s!r}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0.0):
            raise ValueError(f"real_time_factor must be finite and >= 0, got "
                             f"{self.real_time_factor!r}")
        if not (math.isfinite(self.max_lag_s) and self.max_lag_s > 0.0):
            raise ValueError(f"max_lag_s must be finite and > 0, got {self.max_lag_s!r}")

    def anchor(self, wall_s: float, periods: int) -> None:
        """(Re)start pacing at wall time ``wall_s`` with ``periods`` stepped."""
        self.anchor_wall_s, self.anchor_periods = float(wall_s), int(periods)

    @property
    def lag_max(self) -> int:
        return max(1, round(self.max_lag_s / self.period_s))

    def due(self, wall_s: float, periods: int) -> tuple[int, int]:
        """(periods to step now, periods dropped) at wall time ``wall_s`` with ``periods``
        stepped; a drop counts an overrun and moves the anchor (module docstring)."""
        if self.real_time_factor == 0.0:
            return self.fixed_periods, 0
        target = self.anchor_periods + self.real_time_factor * (
            wall_s - self.anchor_wall_s) / self.period_s
        n = int(math.floor(target - periods + 1e-9))
        if n > self.lag_max:
            dropped = n - self.lag_max
            self.overruns += 1
            n = self.lag_max
            self.anchor(wall_s, periods + n)
            return n, dropped
        return max(n, 0), 0
