"""A steady-state 2-state Kalman filter (position-like value and its rate), openpilot's KF1D."""
from __future__ import annotations


class KF1D:
  """x = [value, rate]; constant-rate model with a fixed (steady-state) gain K."""

  def __init__(self, x0: tuple[float, float], dt: float, K: tuple[float, float]):
    self.x = [float(x0[0]), float(x0[1])]
    self.dt = dt
    self.K = K

  def update(self, z: float) -> tuple[float, float]:
    value = self.x[0] + self.dt * self.x[1]
    rate = self.x[1]
    innovation = z - value
    self.x = [value + self.K[0] * innovation, rate + self.K[1] * innovation]
    return self.x[0], self.x[1]

  def reset(self, value: float, rate: float = 0.0) -> None:
    self.x = [float(value), float(rate)]
