"""Linear ACC (constant time headway on the LEAD speed): the authors' fork as they ran it, or the paper's law.

`plannerParams.linearVariant`:
- `fork` (default, REFERENCE §7, the acc_cam branch's adaptivecruise): the desired relative speed in
  four portions of the gap error e = d - s_des (s_des = delta + tau v_lead):
    e < 0:                v_rel = max(min(runaway / s_des * e, e l / 3), -runaway)   (1/3 of the slope)
    0 <= e < x_lp:        v_rel = max(e l, -runaway)                                 (linear)
    e >= x_lp:            v_rel = sqrt(2 (e - x_po) p)                               (parabola, tangent at x_lp)
  with l(v_lead), p(v_lead) the linear and parabola slopes, x_lp = p / l^2, x_po = p / (2 l^2); and the
  acceleration limits of calc_acc_accel_limits (coasting, lead-braking correction, critical decel).
- `paper` (REFERENCE §1): v_target = v_lead + max(e k(v_lead), -runaway), the 0.8.3 acceleration limits.

Either way v_target >= 0 and the planner does NOT rate-limit it: Algorithm 1 (longcontrol) moves v_pid
toward it within the plan's [a_min, a_max]. The limits' coasting logic is evaluated at the PID setpoint
v_pid (controlsState.vPid of the previous control step), as the fork passes LoC.v_pid to its planner.

Every function below is a pure function of scalars or NumPy arrays (numeric.py helpers), so the batch
engine runs this very code over a batch axis.
"""
from __future__ import annotations

import time

from selfdrive.common.numeric import clip, interp, maximum, minimum, param, sqrt, table, where
from selfdrive.controls.lib.drive_helpers import accel_limits
from selfdrive.controls.lib.planners.base import Plan

# The fork's cruise limits (acc_cam), over v_ego
FORK_CRUISE_BP = (0.0, 5.0, 10.0, 20.0, 40.0)                 # m/s
FORK_A_CRUISE_MIN_V = (-1.0, -0.8, -0.67, -0.5, -0.30)        # m/s^2
FORK_A_CRUISE_MAX_V = (1.0, 1.0, 0.8, 0.5, 0.30)              # m/s^2
# lead acceleration: only braking counts, beyond a 0.5 m/s^2 noise threshold; ignored at standstill
A_LEAD_NOISE = 0.5                                            # m/s^2
A_LEAD_LOW_SPEED_BP, A_LEAD_LOW_SPEED_V = (0.0, 10.0), (0.0, 1.0)
A_LEAD_CONTR_GAIN = 0.8
V_COAST_SHIFT_TIME = 1.0                                      # s
# positive limit: coasting above v_coast; otherwise cruise + a correction for a faster/slower lead
A_COAST_MIN = -1.0                                            # m/s^2, never coast harder
COAST_D_OFFSET = 4.0                                          # m, d_oc = s_des / 2 - 4
A_CORR_BY_SPEED_BP, A_CORR_BY_SPEED_V = (0.0, 5.0, 20.0), (0.4, 0.4, 0.0)
# negative limit: the decel that stops 1 m behind the lead at 1 m/s slower, plus a margin
DECEL_OFFSET_BP, DECEL_OFFSET_V = (0.0, 4.0, 15.0, 30.0, 40.0), (-0.3, -0.5, -0.5, -0.4, -0.3)
CRITICAL_D_OFFSET, CRITICAL_V_OFFSET = 1.0, 1.0               # m, m/s
TARGET_ABOVE_EGO = 0.5                                        # m/s: v_target this far above v_ego keeps cruise a_min
A_SAT = (-10.0, 5.0)                                          # m/s^2, arbitrary bounds of both limits


def desired_distance(v_lead, delta, tau):
  """s_des = delta + tau v_lead (m)."""
  return delta + tau * v_lead


def fork_desired_speed(d_rel, v_lead, s_des, l_slope, p_slope, max_runaway):
  """The fork's desired speed behind a lead, its four portions (REFERENCE §7). Slopes in 1/s and m/s^2."""
  e = d_rel - s_des
  x_lp = p_slope / l_slope ** 2        # where the line meets the parabola (tangent)
  x_po = p_slope / (2.0 * l_slope ** 2)
  close = maximum(minimum(max_runaway / s_des * e, e * l_slope / 3.0), -max_runaway)
  line = maximum(e * l_slope, -max_runaway)
  parabola = sqrt(maximum(2.0 * (e - x_po) * p_slope, 0.0))
  return v_lead + where(e < 0.0, close, where(e < x_lp, line, parabola))


def paper_desired_speed(d_rel, v_lead, s_des, k, max_runaway):
  """The paper's linear law: v_lead + max((d - s_des) k, -runaway) (REFERENCE §1)."""
  return v_lead + maximum((d_rel - s_des) * k, -max_runaway)


def critical_decel(d_rel, v_rel, d_offset, v_offset):
  """The decel (<= 0) that stops closing in d_offset behind the lead, v_rel = v_ego - v_lead (+ v_offset)."""
  return -maximum(0.0, v_rel + v_offset) ** 2 / maximum(2.0 * (d_rel - d_offset), 0.5)


def lead_accel_terms(a_lead, v_lead):
  """(a_lead_p, a_lead_contr): the lead's braking beyond the noise threshold, and its share in the limits."""
  a_lead_p = minimum(a_lead + A_LEAD_NOISE, 0.0)
  return a_lead_p, A_LEAD_CONTR_GAIN * a_lead_p * interp(v_lead, A_LEAD_LOW_SPEED_BP, A_LEAD_LOW_SPEED_V)


def coast_speed(v_lead, v_target, a_lead_p):
  """v_coast: above it the fork coasts (a_max <= 0) instead of accelerating toward v_target."""
  return minimum((v_lead + v_target) / 2.0 + maximum(a_lead_p * V_COAST_SHIFT_TIME, -v_lead), v_target)


def fork_cruise_limits(v_ego):
  """(a_min, a_max) of the fork's cruise tables."""
  return interp(v_ego, FORK_CRUISE_BP, FORK_A_CRUISE_MIN_V), interp(v_ego, FORK_CRUISE_BP, FORK_A_CRUISE_MAX_V)


def fork_accel_limits(d_rel, s_des, v_ego, v_pid, v_lead, a_lead, v_target):
  """calc_acc_accel_limits of the fork: (a_min, a_max) behind a lead, m/s^2. v_target is the lead's desired
  speed; the positive limit's coasting is evaluated at the PID setpoint v_pid."""
  a_min, a_max = fork_cruise_limits(v_ego)
  a_lead_p, a_lead_contr = lead_accel_terms(a_lead, v_lead)
  v_coast = coast_speed(v_lead, v_target, a_lead_p)
  # positive limit
  d_oc = s_des / 2.0 - COAST_D_OFFSET
  a_coast = maximum(critical_decel(d_rel, v_pid - v_lead, d_oc, 0.0) + a_lead_contr, A_COAST_MIN)
  a_max_coasting = where(d_rel > d_oc + 0.1, a_coast, A_COAST_MIN)
  a_max_cruise = a_max + interp(v_ego, A_CORR_BY_SPEED_BP, A_CORR_BY_SPEED_V) * clip((v_lead - v_ego) / 4.0, -0.5, 1.0)
  a_max = where(v_pid > minimum(v_coast, v_target), a_max_coasting, a_max_cruise)
  # negative limit
  a_min_lead = minimum(interp(v_lead, DECEL_OFFSET_BP, DECEL_OFFSET_V)
                       + critical_decel(d_rel, v_ego - v_lead, CRITICAL_D_OFFSET, CRITICAL_V_OFFSET)
                       + a_lead_contr, a_min)
  a_min = where(v_target - v_ego > TARGET_ABOVE_EGO, a_min,
                where(d_rel > CRITICAL_D_OFFSET + 0.01, a_min_lead, A_SAT[0]))
  a_min = minimum(a_min, a_max)
  return clip(a_min, A_SAT[0], A_SAT[1]), clip(a_max, A_SAT[0], A_SAT[1])


def linear_plan(variant, d_rel, v_lead, a_lead, has_lead, v_ego, v_pid, v_cruise, delta, tau,
                l_bp, l_v, p_bp, p_v, max_runaway):
  """(v_target, a_min, a_max) of the linear planner. `variant` is "fork" or "paper" (a configuration
  string, not a per-vehicle array). Without a lead: the cruise speed and the variant's cruise limits."""
  s_des = desired_distance(v_lead, delta, tau)
  l_slope = interp(v_lead, l_bp, l_v)
  if variant == "fork":
    v_follow = fork_desired_speed(d_rel, v_lead, s_des, l_slope, interp(v_lead, p_bp, p_v), max_runaway)
    lead_min, lead_max = fork_accel_limits(d_rel, s_des, v_ego, v_pid, v_lead, a_lead, v_follow)
    cruise_min, cruise_max = fork_cruise_limits(v_ego)
    a_min, a_max = where(has_lead, lead_min, cruise_min), where(has_lead, lead_max, cruise_max)
  else:
    v_follow = paper_desired_speed(d_rel, v_lead, s_des, l_slope, max_runaway)
    a_min, a_max = accel_limits(v_ego, has_lead, a_lead)
  v_target = maximum(where(has_lead, minimum(v_follow, v_cruise), v_cruise), 0.0)
  return v_target, a_min, a_max


def linear_acc_update(variant, v_ego, v_ref, cruise_speed, d_rel, v_lead, a_lead, has_lead, delta, tau, l_bp, l_v,
                      p_bp, p_v, max_runaway, default_cruise, dt):
  """LinearAccPlanner.update's numbers as a pure function: -> (v_target, a_target, v_start, a_start, a_min, a_max).
  v_ref: the PID setpoint of the last control step (or v_ego); cruise_speed: cruiseState.speed (0: the default).

  a_target is the mean rate at which Algorithm 1 moves v_pid toward v_target over the next planner step,
  clip((v_target - v_ref) / dt_hat, a_min, a_max): informational, PI has no feedforward. The plan starts at
  v_start = v_ref."""
  v_cruise = where(cruise_speed > 0, cruise_speed, default_cruise)
  v_target, a_min, a_max = linear_plan(variant, d_rel, v_lead, a_lead, has_lead, v_ego, v_ref, v_cruise, delta, tau,
                                       l_bp, l_v, p_bp, p_v, max_runaway)
  a_target = clip((v_target - v_ref) / dt, a_min, a_max)
  return v_target, a_target, v_ref, a_target, a_min, a_max


class LinearAccPlanner:
  source = "linear"

  def __init__(self, CP):
    pp = CP.plannerParams
    self.variant = str(pp.linearVariant)
    if self.variant not in ("fork", "paper"):   # e.g. a log recorded before the field existed
      raise ValueError(f"plannerParams.linearVariant {self.variant!r}: expected fork or paper")
    # numbers and tables of one CarParams, or of a batch's stacked CarParams (arrays, tools/sim/batch)
    self.delta = param(pp.jamDistance)
    self.tau = param(pp.linearTimeHeadway)
    self.l_table = table(pp.linearKBP, pp.linearKV)
    self.p_table = table(pp.linearPBP, pp.linearPV)
    self.max_runaway = param(pp.maxRunawaySpeed)
    self.default_cruise = param(pp.cruiseSpeed)
    self.dt = param(CP.radarTimeStep)

  def update(self, car_state, lead, t: float, v_pid=None) -> Plan:
    """v_pid: the PID setpoint of the last control step (controlsState.vPid); None = v_ego (linear_acc_update)."""
    t0 = time.perf_counter()
    v_ego = car_state.vEgo
    v_target, a_target, v_start, a_start, a_min, a_max = linear_acc_update(
      self.variant, v_ego, v_ego if v_pid is None else v_pid, car_state.cruiseState.speed, lead.dRel, lead.vLead,
      lead.aLeadK, lead.status, self.delta, self.tau, *self.l_table, *self.p_table, self.max_runaway,
      self.default_cruise, self.dt)
    return Plan(v_target, a_target, v_start, a_start, self.source, time.perf_counter() - t0, lead.status, a_min, a_max)
