"""PI / PIF controller with openpilot's integrator rules (works on scalars and NumPy arrays).

    control = k_p(v) e + i + k_f ff,   i += k_i(v) e dt   (e = setpoint - measurement)

The integrator only takes a new value when it moves the output away from a limit it is pushing
against, or when it moves toward the error's sign; it is frozen on request, and unwinds at
0.3 /s while overridden. An optional `convert` maps the accel demand to the actuator command
(compute_gb) before the limits apply, as openpilot's PIController does.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from selfdrive.common.numeric import clip, interp, logical_not, param, sign, table, where

Gain = float | tuple[Sequence[float], Sequence[float]]


def _gain_fn(g: Gain) -> Callable:
  if isinstance(g, (int, float)):
    value = float(g)
    return lambda speed: value
  bp, v = table(*g)   # one table, or one per batch element (2-D arrays)
  return lambda speed: interp(speed, bp, v)


class PIDController:
  def __init__(self, k_p: Gain, k_i: Gain, k_f: float = 0.0, pos_limit: float = 1e9, neg_limit: float = -1e9,
               rate: float = 100.0, convert: Callable | None = None):
    self._k_p = _gain_fn(k_p)
    self._k_i = _gain_fn(k_i)
    self.k_f = param(k_f)
    self.pos_limit = pos_limit
    self.neg_limit = neg_limit
    self.i_rate = 1.0 / rate
    self.i_unwind_rate = 0.3 / rate
    self.convert = convert or (lambda x: x)
    self.reset()

  def reset(self, i=0.0) -> None:
    self.p = 0.0
    self.i = i
    self.f = 0.0
    self.control = 0.0

  def k_p(self, speed):
    return self._k_p(speed)

  def k_i(self, speed):
    return self._k_i(speed)

  def update(self, setpoint, measurement, speed=0.0, feedforward=0.0, freeze_integrator=False, override=False):
    """One step; returns the limited output (in `convert`'s units). Terms stay in p, i, f."""
    error = setpoint - measurement
    self.p = error * self.k_p(speed)
    self.f = feedforward * self.k_f

    i = self.i + error * self.k_i(speed) * self.i_rate
    control = self.convert(self.p + self.f + i)
    # Accept the new integral when it drives the output away from a saturated limit, or toward
    # the error's sign; never while frozen.
    accept = (((error >= 0) & ((control <= self.pos_limit) | (i < 0.0)))
              | ((error <= 0) & ((control >= self.neg_limit) | (i > 0.0))))
    accept = accept & logical_not(freeze_integrator)
    unwound = self.i - self.i_unwind_rate * sign(self.i)
    self.i = where(override, unwound, where(accept, i, self.i))

    self.control = clip(self.convert(self.p + self.f + self.i), self.neg_limit, self.pos_limit)
    return self.control
