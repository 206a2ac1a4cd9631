"""PI / PIF controller with openpilot's integrator rules (works on scalars and NumPy arrays).

    control = k_p(v) e + i + k_f ff,   i += k_i(v) e dt   (e = setpoint - measurement)

The integrator only takes a new value when it moves the output away from a limit it is pushing
against, or when it moves toward the error's sign; it is frozen on request, and unwinds at
0.3 /s while overridden. An optional `scale` maps the accel demand to the actuator command (compute_gb:
gb = accel / S) before the limits apply, as openpilot's PIController's convert does. The step itself is the
pure function pid_step, which the class, LongControl and the batch engine's compiled kernel all run.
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


def pid_step(i, error, k_p, k_i, k_f, feedforward, pos_limit, neg_limit, i_rate, i_unwind_rate, scale,
             freeze_integrator, override):
  """One step as a pure function (scalars or arrays; compiled by the batch engine's kernel): -> (p, i, f, control).
  k_p, k_i: the gains at this step's speed; the output is (p + f + i) / scale, limited (scale: compute_gb's S,
  1.0 for none)."""
  p = error * k_p
  f = feedforward * k_f
  i_new = i + error * k_i * i_rate
  control = (p + f + i_new) / scale
  # Accept the new integral when it drives the output away from a saturated limit, or toward
  # the error's sign; never while frozen.
  accept = (((error >= 0) & ((control <= pos_limit) | (i_new < 0.0)))
            | ((error <= 0) & ((control >= neg_limit) | (i_new > 0.0))))
  accept = accept & logical_not(freeze_integrator)
  unwound = i - i_unwind_rate * sign(i)
  i = where(override, unwound, where(accept, i_new, i))
  return p, i, f, clip((p + f + i) / scale, neg_limit, pos_limit)


class PIDController:
  def __init__(self, k_p: Gain, k_i: Gain, k_f: float = 0.0, pos_limit: float = 1e9, neg_limit: float = -1e9,
               rate: float = 100.0, scale=1.0):
    self._k_p = _gain_fn(k_p)
    self._k_i = _gain_fn(k_i)
    self.k_f = param(k_f)
    self.pos_limit = pos_limit
    self.neg_limit = neg_limit
    self.i_rate = 1.0 / rate
    self.i_unwind_rate = 0.3 / rate
    self.scale = param(scale)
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
    """One step; returns the limited output (in `scale`'s units). Terms stay in p, i, f."""
    self.p, self.i, self.f, self.control = pid_step(self.i, setpoint - measurement, self.k_p(speed), self.k_i(speed),
                                                    self.k_f, feedforward, self.pos_limit, self.neg_limit,
                                                    self.i_rate, self.i_unwind_rate, self.scale, freeze_integrator,
                                                    override)
    return self.control
