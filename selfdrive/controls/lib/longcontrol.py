"""LongControl: setpoints from the plan (Algorithm 1 or 2), PI/PIF, compute_gb, stop/start states.

Works on scalars and on NumPy arrays (a batch of vehicles): states are ints, branches are
np.where-style selections, so one implementation serves the simulator, replay and the batch.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from selfdrive.common.numeric import clip, interp, logical_not, maximum, minimum, param, table, where
from selfdrive.common.realtime import DT_CTRL
from selfdrive.controls.lib.pid import PIDController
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
    self.pid = PIDController(table(tuning.kpBP, tuning.kpV), table(tuning.kiBP, tuning.kiV),
                             k_f=param(tuning.kf), rate=1.0 / DT_CTRL, convert=self.compute_gb)
    self.gas_max = table(CP.gasMaxBP, CP.gasMaxV)
    self.brake_max = table(CP.brakeMaxBP, CP.brakeMaxV)
    self.min_speed_can = param(CP.minSpeedCan)
    self.stopping_control = bool(CP.stoppingControl)
    self.state = OFF
    self.v_pid = v_ego
    self.last_output_gb = 0.0

  def compute_gb(self, control):
    """gb = control / S (the paper's compute_gb)."""
    return control / self.S

  def reset(self, v_pid) -> None:
    self.pid.reset()
    self.v_pid = v_pid

  def update(self, active, v_ego, brake_pressed, gas_pressed, standstill, cruise_standstill,
             v_target, a_target, v_start, a_start, a_min, a_max, plan_age) -> LongControlOutput:
    """One 100 Hz step. plan_age: s since the plan was made (t - t_hat)."""
    gas_max = interp(v_ego, *self.gas_max)
    brake_max = interp(v_ego, *self.brake_max)
    output_gb = self.last_output_gb
    self.state = long_control_state_trans(active, self.state, v_ego, v_target, self.v_pid, output_gb,
                                          brake_pressed, cruise_standstill)
    v_ego_pid = maximum(v_ego, self.min_speed_can)  # CAN reads 0 below min speed: avoid jumps

    if self.use_alg2:
      dt = clip(plan_age, 0.0, PLAN_DT)
      v_pid, a_pid = interpolate_plan(v_start, a_start, a_target, dt, PLAN_DT)
    else:
      v_pid = v_pid_linear(self.v_pid, v_ego_pid, v_target, a_max, a_min, DT_CTRL, self.overshoot_allowance)
      a_pid = 0.0 * v_pid
    feedforward = a_pid if self.use_feedforward else 0.0 * a_pid

    in_pid = (self.state == PID) & logical_not(gas_pressed)
    stopping = (self.state == STOPPING) & logical_not(gas_pressed)
    starting = (self.state == STARTING) & logical_not(gas_pressed)
    self.pid.pos_limit, self.pid.neg_limit = gas_max, -brake_max
    prevent_overshoot = (not self.stopping_control) & (v_ego < 1.5) & (v_target < 0.7)
    pid_gb = self.pid.update(v_pid, v_ego_pid, speed=v_ego_pid, feedforward=feedforward,
                             freeze_integrator=prevent_overshoot)
    pid_gb = where(prevent_overshoot, minimum(pid_gb, 0.0), pid_gb)

    stop_gb = where(logical_not(standstill) | (output_gb > -BRAKE_STOPPING_TARGET),
                    output_gb - STOPPING_BRAKE_RATE * DT_CTRL, output_gb)
    stop_gb = clip(stop_gb, -brake_max, gas_max)
    start_gb = where(output_gb < -BRAKE_THRESHOLD_TO_PID, output_gb + STARTING_BRAKE_RATE * DT_CTRL, output_gb)
    gb = where(in_pid, pid_gb, where(stopping, stop_gb, where(starting, start_gb, 0.0 * output_gb)))

    zero = 0.0 * gb
    p, i, f = (where(in_pid, self.pid.p, zero), where(in_pid, self.pid.i, zero), where(in_pid, self.pid.f, zero))
    # Outside pid the controller is reset: v_pid follows the car, the integrator is empty.
    self.pid.i = i
    self.v_pid = where(in_pid, v_pid, where(stopping | starting, v_ego, v_ego_pid))
    self.last_output_gb = gb
    control = where(in_pid, p + i + f, gb * self.S)
    return LongControlOutput(gb, control, p, i, f, self.v_pid, where(in_pid, a_pid, zero), self.state)
