"""Sim switches: documented ways to take one element of the system out of a simulated run, for the side runs
that look for the cause of a result (`longpilot paper`) and for anyone asking "what if this were not there?".

Each switch is a named wrapper around a daemon's step class in the lockstep simulator; the batch engine
applies the same values to the same message fields at the same tick (tools/sim/batch/engine.py); the
real-time stack never uses them. `longpilot sim --sim-switch NAME` (repeatable) turns one on for every follower.

  no-plan-accel-limits   the plan's acceleration limits (longitudinalPlan.aTargetMin / aTargetMax: the
                         fork's calc_acc_accel_limits with its coasting rule, or openpilot 0.8.3's comfort
                         tables) are replaced by the Bosch command range [-3.5, 2.0] m/s^2 before controlsd
                         reads them, so Algorithm 1 moves v_pid toward v_target as fast as the car can be
                         commanded. The planner itself (its v_target) is unchanged.
"""
from __future__ import annotations

from selfdrive.controls.lib.drive_helpers import ACCEL_HARD_MAX, ACCEL_HARD_MIN

NO_PLAN_ACCEL_LIMITS = "no-plan-accel-limits"
WIDE_PLAN_LIMITS = (ACCEL_HARD_MIN, ACCEL_HARD_MAX)   # m/s^2: the plan limits with that switch (both engines)

SWITCHES = {
  "no-plan-accel-limits": "the plan's acceleration limits become the Bosch range [-3.5, 2.0] m/s^2",
}


class WideOpenPlanLimits:
  """plannerd with its published acceleration limits widened to the Bosch command range."""

  def __init__(self, inner):
    self.inner = inner
    self.subscribes, self.publishes, self.trigger = inner.subscribes, inner.publishes, inner.trigger
    self.rate_hz = inner.rate_hz

  def step(self, sm, t: float):
    out = self.inner.step(sm, t)
    for service, msg in out:
      if service == "longitudinalPlan":
        msg.longitudinalPlan.aTargetMin, msg.longitudinalPlan.aTargetMax = WIDE_PLAN_LIMITS
    return out


def check(names) -> tuple[str, ...]:
  """The switch names, or ValueError naming an unknown one."""
  for n in names:
    if n not in SWITCHES:
      raise ValueError(f"unknown sim switch {n!r}; choose from {', '.join(SWITCHES)}")
  return tuple(names)


def plannerd(step, names) -> object:
  """plannerd's step class with the switches that act on it."""
  return WideOpenPlanLimits(step) if NO_PLAN_ACCEL_LIMITS in names else step
