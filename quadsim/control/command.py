"""The speed command a run follows: forward speed as a piecewise-linear function of time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.errors import ConfigError
from quadsim.gait import Gait


@dataclass(frozen=True)
class SpeedCommand:
    """Commanded forward speed v(t), piecewise linear.

    Zero before the first knot, linear between knots, the last knot's speed after it. The
    controller feeds ``dv/dt`` forward into the trunk's desired acceleration, so a ramp is
    followed without lag; the knots are the corners of the profile.
    """

    times: tuple[float, ...]
    """Knot times, increasing [s]."""
    speeds: tuple[float, ...]
    """Forward speed at each knot [m/s]."""

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        if len(self.times) == 0 or len(self.times) != len(self.speeds):
            raise ConfigError("speed command: times and speeds need the same, non-zero length")
        if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
            raise ConfigError(f"speed command: knot times {list(self.times)} must increase")
        if not np.all(np.isfinite(self.speeds)):
            raise ConfigError(f"speed command: speeds {list(self.speeds)} must be finite")

    @classmethod
    def for_gait(cls, gait: Gait) -> SpeedCommand:
        """Standing until the gait starts, then up to its speed over ``ramp_cycles`` cycles.

        The same start as the servo gait, whose step length grows over those cycles.
        """
        t0 = gait.start_time
        ramp = gait.ramp_cycles * gait.period
        if ramp == 0:
            return cls((t0,), (gait.speed,))
        return cls((t0, t0 + ramp), (0.0, gait.speed))

    def at(self, t: float) -> tuple[float, float]:
        """(speed [m/s], acceleration [m/s^2]) at time ``t``."""
        times, speeds = self.times, self.speeds
        if t < times[0]:
            return 0.0, 0.0
        for k in range(1, len(times)):
            if t < times[k]:
                span = times[k] - times[k - 1]
                slope = (speeds[k] - speeds[k - 1]) / span
                return speeds[k - 1] + slope * (t - times[k - 1]), slope
        return speeds[-1], 0.0
