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
