"""The loop's time in continuous mode: each command held for the measured period between two frames."""

from __future__ import annotations

import math

from uvservo.config import RunConfig
from uvservo.record import ServoRecord

__all__ = ["PERIOD_BOUNDS", "Period"]


#: the measured period of continuous control is kept within these multiples of run.dt_s
PERIOD_BOUNDS = (0.25, 4.0)


class Period:
    """Continuous control: each command is held for the period between the last two observations' timestamps.

    Within :data:`PERIOD_BOUNDS` times ``run.dt_s`` (a frame that comes late
    or twice does not make a command many times larger or none); ``run.dt_s``
    at the first step and whenever the camera gives no timestamp.
    """

    def __init__(self, rc: RunConfig, record: ServoRecord):
        self.record = record
        record.timing = (f"continuous: every command held for the measured period between observation timestamps, "
                         f"within [{PERIOD_BOUNDS[0]:g}, {PERIOD_BOUNDS[1]:g}] x run.dt_s = {rc.dt_s:g} s")
        self.nominal = rc.dt_s
        self.low, self.high = PERIOD_BOUNDS[0] * rc.dt_s, PERIOD_BOUNDS[1] * rc.dt_s
        self.first: float | None = None
        self.last: float | None = None
        self.t_s = 0.0
        self.measured = self.missing = 0

    def observe(self, k: int, timestamp_s: float | None) -> float:
        """The period, s, to hold the command of step ``k`` for; :attr:`t_s` the step's loop time."""
        if timestamp_s is None or not math.isfinite(timestamp_s):
            if not self.missing:
                self.record.timing = (f"continuous: the camera gave no timestamp from step {k} on; those commands "
                                      f"held for run.dt_s = {self.nominal:g} s")
            self.missing += 1
            self.t_s = k * self.nominal if self.first is None else self.t_s + self.nominal
            return self.nominal
        if self.first is None:
            self.first = timestamp_s
        dt = self.nominal
        if self.last is not None:
            dt = min(max(timestamp_s - self.last, self.low), self.high)
            self.measured += 1
        self.last = timestamp_s
        self.t_s = timestamp_s - self.first
        return dt
