"""LongControl: setpoints from the plan (Algorithm 1 or 2), PI/PIF, compute_gb, stop/start states.

Works on scalars and on NumPy arrays (a batch of vehicles): states are ints, branches are
np.where-style selections, so one implementation serves the simulator, replay and the batch.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from selfdrive.common.numeric import clip, interp, logical_not, maximum, minimum, param, table, where
from selfdrive.common.realtime import DT_CTRL
from selfdrive.controls.lib.pid import PIDController, pid_step
from selfdrive.controls.lib.planners.base import PLAN_DT, interpolate_plan


class LongCtrlState(IntEnum):
  off = 0
  pid = 1
  stopping = 2
  starting = 3


STOPPING_EGO_SPEED = 0.5       # m/s
STOPPING_TARGET_SPEED = 0.31   # m/s, MIN_CAN_SPEED + 0.01
STARTING_TARGET_SPEED = 0.5    # m/s
BRAKE_THRESHOLD_TO_PID = 0.2   # gb
STOPPING_BRAKE_RATE = 0.2      # gb/s while stopping
STARTING_BRAKE_RATE = 0.8      # gb/s while releasing the brake to start
BRAKE_STOPPING_TARGET = 0.5    # gb held at standstill

OFF, PID, STOPPING, STARTING = (int(s) for s in LongCtrlState)


def long_control_state_trans(active, state, v_ego, v_target, v_pid, output_gb, brake_pressed, cruise_standstill):
  stopping = (((v_ego < 2.0) & cruise_standstill)
              | ((v_ego < STOPPING_EGO_SPEED)
                 & (((v_pid < STOPPING_TARGET_SPEED) & (v_target < STOPPING_TARGET_SPEED)) | brake_pressed)))
  starting = (v_target > STARTING_TARGET_SPEED) & logical_not(cruise_standstill)
  new = where(state == OFF, PID, state)
  new = where((state == PID) & stopping, STOPPING, new)
  new = where((state == STOPPING) & starting, STARTING, new)
  new = where((state == STARTING) & stopping, STOPPING,
              where((state == STARTING) & (output_gb >= -BRAKE_THRESHOLD_TO_PID), PID, new))
  return where(active, new, OFF)


def v_pid_linear(v_pid, v_ego, v_target, a_max, a_min, dt, overshoot_allowance):
  """Algorithm 1: pull v_pid back within the overshoot allowance of v_ego, then move it toward
  v_target no faster than the acceleration limits."""
  oa = overshoot_allowance
  v_pid = where((v_pid > v_ego + oa) & (v_target < v_pid), maximum(v_target, v_ego + oa),
                where((v_pid < v_ego - oa) & (v_target > v_pid), minimum(v_target, v_ego - oa), v_pid))
  return clip(v_target, v_pid + a_min * dt, v_pid + a_max * dt)


PID_RATE = 1.0 / DT_CTRL   # Hz: LongControl's PID runs every control step
PID_I_RATE, PID_I_UNWIND_RATE = 1.0 / PID_RATE, 0.3 / PID_RATE   # as PIDController(rate=PID_RATE) has them


def long_control_step(state, v_pid_prev, i_prev, last_gb, active, v_ego, brake_pressed, gas_pressed, standstill,
                      cruise_standstill, v_target, a_target, v_start, a_start, a_min, a_max, plan_age,
                      use_alg2, use_feedforward, stopping_control, S, overshoot_allowance, kp, ki, k_f, gas_max_table,
                      brake_max_table, min_speed_can):
  """One 100 Hz step as a pure function (scalars or arrays; the batch engine's kernel compiles it): the state
  (LongCtrlState, v_pid, the PID's integrator, the last gb) in, -> (gb, control, p, i, f, v_pid, a_pid, state).
  plan_age: s since the plan was made (t - t_hat); kp, ki and the gas / brake limits are (BP, V) tables as
  numeric.interp takes them. (At most 30 parameters: CPython passes more as *args, which numba cannot inline.)"""
  gas_max = interp(v_ego, gas_max_table[0], gas_max_table[1])
  brake_max = interp(v_ego, brake_max_table[0], brake_max_table[1])
  output_gb = last_gb
  state = long_control_state_trans(active, state, v_ego, v_target, v_pid_prev, output_gb, brake_pressed,
                                   cruise_standstill)
  v_ego_pid = maximum(v_ego, min_speed_can)  # CAN reads 0 below min speed: avoid jumps

  if use_alg2:
    dt = clip(plan_age, 0.0, PLAN_DT)
    v_pid, a_pid = interpolate_plan(v_start, a_start, a_target, dt, PLAN_DT)
  else:
    v_pid = v_pid_linear(v_pid_prev, v_ego_pid, v_target, a_max, a_min, DT_CTRL, overshoot_allowance)
    a_pid = 0.0 * v_pid
  feedforward = a_pid if use_feedforward else 0.0 * a_pid

  in_pid = (state == PID) & logical_not(gas_pressed)
  stopping = (state == STOPPING) & logical_not(gas_pressed)
  starting = (state == STARTING) & logical_not(gas_pressed)
  prevent_overshoot = (not stopping_control) & (v_ego < 1.5) & (v_target < 0.7)
  pid_p, pid_i, pid_f, pid_gb = pid_step(i_prev, v_pid - v_ego_pid, interp(v_ego_pid, kp[0], kp[1]),
                                         interp(v_ego_pid, ki[0], ki[1]), k_f, feedforward, gas_max, -brake_max,
                                         PID_I_RATE, PID_I_UNWIND_RATE, S, prevent_overshoot, False)
  pid_gb = where(prevent_overshoot, minimum(pid_gb, 0.0), pid_gb)

  stop_gb = where(logical_not(standstill) | (output_gb > -BRAKE_STOPPING_TARGET),
                  output_gb - STOPPING_BRAKE_RATE * DT_CTRL, output_gb)
  stop_gb = clip(stop_gb, -brake_max, gas_max)
  start_gb = where(output_gb < -BRAKE_THRESHOLD_TO_PID, output_gb + STARTING_BRAKE_RATE * DT_CTRL, output_gb)
  gb = where(in_pid, pid_gb, where(stopping, stop_gb, where(starting, start_gb, 0.0 * output_gb)))

  zero = 0.0 * gb
  p, i, f = where(in_pid, pid_p, zero), where(in_pid, pid_i, zero), where(in_pid, pid_f, zero)
  # Outside pid the controller is reset: v_pid follows the car, the integrator is empty.
  v_pid = where(in_pid, v_pid, where(stopping | starting, v_ego, v_ego_pid))
  control = where(in_pid, p + i + f, gb * S)
  return gb, control, p, i, f, v_pid, where(in_pid, a_pid, zero), state


@dataclass
class LongControlOutput:
  gb: object          # gas/brake in [-1, 1], brake negative
  control: object     # accel demand, m/s^2 (gb * S)
  p: object           # P, I, F terms, m/s^2
  i: object
  f: object
  v_pid: object
  a_pid: object
  state: object       # LongCtrlState value(s)

  @property
  def gas(self):
    return maximum(self.gb, 0.0)

  @property
  def brake(self):
    return maximum(-self.gb, 0.0)


class LongControl:
  """`CP`: CarParams (capnp), or a batch's stacked CarParams (tools/sim/batch: numbers as arrays, gain tables as
  2-D arrays, one row per vehicle). Algorithm 1 for the linear planner, Algorithm 2 for MPC and IDM."""

  def __init__(self, CP, v_ego=0.0):
    self.CP = CP
    tuning = CP.longitudinalTuning
    self.use_alg2 = str(CP.planner) != "linear"
    self.use_feedforward = str(CP.controller) == "pif"
    self.S = param(CP.computeGbScale)
    self.overshoot_allowance = param(tuning.overshootAllowance)
    self.kp, self.ki = table(tuning.kpBP, tuning.kpV), table(tuning.kiBP, tuning.kiV)
    self.pid = PIDController(self.kp, self.ki, k_f=param(tuning.kf), rate=PID_RATE, scale=self.S)
    self.gas_max = table(CP.gasMaxBP, CP.gasMaxV)
    self.brake_max = table(CP.brakeMaxBP, CP.brakeMaxV)
    self.min_speed_can = param(CP.minSpeedCan)
    self.stopping_control = bool(CP.stoppingControl)
    self.state = OFF
    self.v_pid = v_ego
    self.last_output_gb = 0.0

  def reset(self, v_pid) -> None:
    self.pid.reset()
    self.v_pid = v_pid

  def update(self, active, v_ego, brake_pressed, gas_pressed, standstill, cruise_standstill,
             v_target, a_target, v_start, a_start, a_min, a_max, plan_age) -> LongControlOutput:
    """One 100 Hz step (long_control_step on this object's state). plan_age: s since the plan was made."""
    pid = self.pid
    gb, control, p, i, f, self.v_pid, a_pid, self.state = long_control_step(
      self.state, self.v_pid, pid.i, self.last_output_gb, active, v_ego, brake_pressed, gas_pressed, standstill,
      cruise_standstill, v_target, a_target, v_start, a_start, a_min, a_max, plan_age, self.use_alg2,
      self.use_feedforward, self.stopping_control, self.S, self.overshoot_allowance, self.kp, self.ki, pid.k_f,
      self.gas_max, self.brake_max, self.min_speed_can)
    pid.p, pid.i, pid.f = p, i, f
    self.last_output_gb = gb
    return LongControlOutput(gb, control, p, i, f, self.v_pid, a_pid, self.state)
