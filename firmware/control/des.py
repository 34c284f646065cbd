"""Double exponential smoothing (paper eqs. 11-16) with the m-step forecast (15).

Per sample n:  S_n = gamma * x_n + (1 - gamma) * (S_{n-1} + b_{n-1})          (11, 13)
               b_n = lam * (S_n - S_{n-1}) + (1 - lam) * b_{n-1}               (12, 14)
               F_{n+m} = S_n + m * b_n                                          (15)
Initial values (16): S_1 = x_1 and b_1 = x_2 - x_1. That needs the second sample and is
noisy, so the default (PAPER-NOTES) is b_1 = 0; ``paper_initial_trend=True`` follows (16).
gamma and lam are per-sample factors: rescale them if the sampling period changes.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class DoubleExponentialSmoother:
    gamma: float
    lam: float
    paper_initial_trend: bool = False
    smoothed: float | None = None
    trend: float = 0.0
    samples: int = 0
    _first: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.gamma <= 1.0 and 0.0 <= self.lam <= 1.0):
            raise ValueError(f"DES factors must be in [0, 1], got {self.gamma}, {self.lam}")

    def update(self, x: float) -> float:
        """Take sample x_n; returns S_n."""
        self.samples += 1
        if self.smoothed is None:
            self.smoothed, self.trend, self._first = x, 0.0, x
            return x
        if self.samples == 2 and self.paper_initial_trend:
            self.trend = x - self._first  # eq. (16): b_1 = x_2 - x_1
        prev = self.smoothed
        self.smoothed = self.gamma * x + (1.0 - self.gamma) * (prev + self.trend)
        self.trend = self.lam * (self.smoothed - prev) + (1.0 - self.lam) * self.trend
        return self.smoothed

    def forecast(self, m_steps: int) -> float:
        """F_{n+m} = S_n + m * b_n (eq. 15). Raises ``ValueError`` before the first sample."""
        if self.smoothed is None:
            raise ValueError("no sample yet")
        return self.smoothed + m_steps * self.trend

    def reset(self) -> None:
        self.smoothed, self.trend, self.samples = None, 0.0, 0


@dataclass
class TimedSmoother:
    """Eqs. (11)-(14) for samples at irregular instants, with the trend per second:

        S_n = gamma * x_n + (1 - gamma) * (S_{n-1} + b_{n-1} * dt_n)
        b_n = lam * (S_n - S_{n-1}) / dt_n + (1 - lam) * b_{n-1}

    dt_n the time since the previous sample. With a constant dt = Te, b_n * Te is the paper's
    b_n exactly. First sample: S = x and b = 0 (PAPER-NOTES' initial trend). A sample at the
    instant of the previous one (dt = 0) smooths the level and leaves the trend. ``at(t_s)``
    is the forecast (15) at a time rather than m samples ahead. Not the paper's: it runs on
    the marker's position in the odometry frame (``agc.firmware.control.tracking``).
    """

    gamma: float
    lam: float
    level: float | None = None
    trend_per_s: float = 0.0
    t_s: float = 0.0
    samples: int = 0

    def __post_init__(self) -> None:
        if not (0.0 < self.gamma <= 1.0 and 0.0 <= self.lam <= 1.0):
            raise ValueError(f"DES factors must be in (0, 1] and [0, 1], got {self.gamma}, "
                             f"{self.lam}")

    def update(self, t_s: float, x: float) -> float:
        """Take sample x at t_s; returns S_n."""
        self.samples += 1
        if self.level is None:
            self.level, self.trend_per_s, self.t_s = x, 0.0, t_s
            return x
        dt_s = t_s - self.t_s
        prev = self.level
        self.level = self.gamma * x + (1.0 - self.gamma) * (prev + self.trend_per_s * dt_s)
        if dt_s > 0:
            self.trend_per_s = self.lam * (self.level - prev) / dt_s \
                + (1.0 - self.lam) * self.trend_per_s
        self.t_s = max(self.t_s, t_s)
        return self.level

    def at(self, t_s: float) -> float:
        """S_n + b_n (t - t_n). Raises ``ValueError`` before the first sample."""
        if self.level is None:
            raise ValueError("no sample yet")
        return self.level + self.trend_per_s * (t_s - self.t_s)

    def reset(self) -> None:
        self.level, self.trend_per_s, self.samples = None, 0.0, 0
