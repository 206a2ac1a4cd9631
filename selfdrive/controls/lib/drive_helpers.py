"""Acceleration limits used to constrain plans (openpilot 0.8.3 tables, REFERENCE §1)."""
from __future__ import annotations

from selfdrive.common.numeric import interp, where

A_CRUISE_MAX_BP = (0.0, 6.4, 22.5, 40.0)   # m/s
A_CRUISE_MAX_V = (1.2, 1.2, 0.65, 0.4)     # m/s^2
A_CRUISE_MAX_V_FOLLOWING = (1.6, 1.6, 0.65, 0.4)
A_CRUISE_MIN_BP = (0.0, 5.0, 10.0, 20.0, 40.0)
A_CRUISE_MIN_V = (-1.0, -0.8, -0.67, -0.5, -0.3)

ACCEL_HARD_MIN = -3.5   # m/s^2, Bosch ACCEL_COMMAND range
ACCEL_HARD_MAX = 2.0


def accel_limits(v_ego, has_lead, a_lead):
  """(a_min, a_max) m/s^2 for a plan. Cruising uses the comfort tables; behind a lead the plan may
  brake to the hard limit (a comfort floor behind a braking car is a collision), and may use the
  'following an accelerating lead' maximum when the lead accelerates."""
  following_accel = has_lead & (a_lead > 0.0)
  a_max = where(following_accel, interp(v_ego, A_CRUISE_MAX_BP, A_CRUISE_MAX_V_FOLLOWING),
                interp(v_ego, A_CRUISE_MAX_BP, A_CRUISE_MAX_V))
  a_min = where(has_lead, ACCEL_HARD_MIN, interp(v_ego, A_CRUISE_MIN_BP, A_CRUISE_MIN_V))
  return a_min, a_max
