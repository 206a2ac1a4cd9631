"""Intelligent Driver Model planner (the authors' third planner), REFERENCE §1.

    a = a_max [1 - (v/v0)^delta - (s*/s)^2],  s* = s0 + max(0, v T + v (v - v_lead) / (2 sqrt(a_max b)))

Evaluated at the measured v_ego, as the authors' IDM-acc branch does (REFERENCE §7); its output feeds
Algorithm 2 and the PIF controller from the plan's surrogate start state: a_target, with
v_target = v_start + a_target dt_p. Without a lead the interaction term vanishes (free road toward
v0 = cruise speed, clipped to [0.1, 45] m/s).
"""
from __future__ import annotations

import time

from selfdrive.common.numeric import clip, logical_not, maximum, param, sqrt, where
from selfdrive.controls.lib.drive_helpers import accel_limits
from selfdrive.controls.lib.planners.base import PLAN_DT, Plan, interpolate_plan

MIN_GAP = 0.1   # m, keeps s*/s finite when the gap closes to zero


def idm_accel(v, v_lead, gap, has_lead, v0, a_max, b, s0, T, delta):
  s_star = s0 + maximum(0.0, v * T + v * (v - v_lead) / (2.0 * sqrt(a_max * b)))
  interaction = where(has_lead, (s_star / maximum(gap, MIN_GAP)) ** 2, 0.0)
  return a_max * (1.0 - (v / v0) ** delta - interaction)


class IdmPlanner:
  source = "idm"

  def __init__(self, CP):
    pp = CP.plannerParams
    self.a_max, self.b = param(pp.idmAMax), param(pp.idmB)   # floats, or arrays of a batch (tools/sim/batch)
    self.s0, self.T, self.delta = param(pp.idmS0), param(pp.idmT), param(pp.idmDelta)
    self.default_cruise = param(pp.cruiseSpeed)
    self.dt_hat = param(CP.radarTimeStep)
    self.v_start = self.a_start = self.a_target = None

  def update(self, car_state, lead, t: float, v_pid=None) -> Plan:
    t0 = time.perf_counter()
    v_ego, a_ego = car_state.vEgo, car_state.aEgo
    enabled = car_state.cruiseState.enabled
    v0 = clip(where(car_state.cruiseState.speed > 0, car_state.cruiseState.speed, self.default_cruise), 0.1, 45.0)
    if self.v_start is None:
      v_start, a_start = v_ego, a_ego
    else:
      v_start, a_start = interpolate_plan(self.v_start, self.a_start, self.a_target, self.dt_hat, PLAN_DT)
    disengaged = logical_not(enabled)
    v_start, a_start = where(disengaged, v_ego, maximum(v_start, 0.0)), where(disengaged, a_ego, a_start)

    has_lead = lead.status
    a_min, a_max = accel_limits(v_ego, has_lead, lead.aLeadK)
    a = idm_accel(v_ego, lead.vLead, lead.dRel, has_lead, v0, self.a_max, self.b, self.s0, self.T, self.delta)
    a_target = clip(a, a_min, a_max)
    v_target = maximum(v_start + a_target * PLAN_DT, 0.0)
    self.v_start, self.a_start, self.a_target = v_start, a_start, a_target
    return Plan(v_target, a_target, v_start, a_start, self.source, time.perf_counter() - t0, has_lead, a_min, a_max)
