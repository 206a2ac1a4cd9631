"""A steady-state 2-state Kalman filter (position-like value and its rate), openpilot's KF1D."""
from __future__ import annotations


def kf1d_update(value, rate, z, dt: float, K: tuple[float, float]):
  """One constant-rate predict + fixed-gain correct step; scalars or NumPy arrays (a batch of filters)."""
  predicted = value + dt * rate
  innovation = z - predicted
  return predicted + K[0] * innovation, rate + K[1] * innovation

