"""The batch engine's compiled tick for linear-planner vehicles: engine.Chunk's tick, per vehicle, under numba.

Platoons run in parallel (prange: both cores, no processes), ticks in order, each platoon's followers from the
last to the first, so that every follower reads the vehicle ahead in its start-of-tick state (the one ahead
moves after it), exactly the order engine.Chunk.step reproduces (read its docstring for the tick: CAN
quantization, 50 Hz wheels and ACC_CONTROL, 20 Hz radar and planner, Float32 message fields, engagement, the
car's one-tick command latency, delay line, lag, motion). The numbers come from the SAME pure functions the
lockstep engine runs (speed_filter, track_step, linear_acc_update, long_control_step with pid_step,
gb_to_accel_command, quantize, actuator_step, motion_step, metric_step), compiled from their one source through
numeric_jit's overloads of the numeric.py helpers; tests/sim/test_batch_kernel.py holds the kernel equal to
engine.Chunk bit for bit, and test_batch.py holds both equal to the lockstep engine.

What it covers: the linear planner (fork or paper variant) with PI or PIF, any CarParams, actuator strength /
lag / delay, radar noise, the streaming metrics. Not (yet): IDM and MPC planners and traces (engine.Chunk runs
those; run.py chooses, and says which in BatchResult.kernels).
"""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from opendbc.can.dbc import quantize
from selfdrive.car.honda.carstate import KPH_TO_MS, STANDSTILL_SPEED, speed_filter, wheel_speed_mean
from selfdrive.car.honda.hondacan import gb_to_accel_command
from selfdrive.car.honda.radar_interface import MAX_RANGE_M, MAX_REL_SPEED
from selfdrive.common.numeric import clip, f32, isfinite, maximum, minimum, where
from selfdrive.common.numeric_jit import kernel
from selfdrive.common.realtime import DT_CTRL
from selfdrive.controls.lib.longcontrol import OFF, long_control_step
from selfdrive.controls.lib.planners.linear_acc import linear_acc_update
from selfdrive.controls.radard import LEAD_ACCEL_TAU, track_step
from tools.sim.batch.engine import (
  ACC_PERIOD,
  ACCEL_SIG,
  DIST_SIG,
  SPEED_SIG,
  STANDSTILL_MOVING_MPS,
  WHEEL_SIG,
  WHEEL_SPEED_MAX_KPH,
)
from tools.sim.batch.members import READY_TICK
from tools.sim.batch.run import metric_step
from tools.sim.civic_can import MS_TO_KPH, PERIODS
from tools.sim.simulated_civic import RADAR_PERIOD, VEHICLE_LENGTH_M, actuator_step, motion_step

WHEEL_PERIOD = PERIODS["WHEEL_SPEEDS"]
WHEEL_FACTOR, WHEEL_OFFSET = WHEEL_SIG.factor, WHEEL_SIG.offset
DIST_FACTOR, DIST_OFFSET = DIST_SIG.factor, DIST_SIG.offset
SPEED_FACTOR, SPEED_OFFSET, SPEED_MIN, SPEED_MAX = SPEED_SIG.factor, SPEED_SIG.offset, SPEED_SIG.minimum, \
    SPEED_SIG.maximum
ACCEL_FACTOR, ACCEL_OFFSET = ACCEL_SIG.factor, ACCEL_SIG.offset

# per-vehicle state, the kernel's in/out arrays (floats, then the integer and boolean ones)
FLOAT_STATE = ("x", "v", "a", "v_raw", "v_ego", "a_ego", "trk_v", "trk_a", "trk_tau", "v_target", "a_target",
               "v_start", "a_start", "a_min", "a_max", "ctl_v_pid", "ctl_gb", "loc_v_pid", "loc_i", "loc_gb",
               "car_cmd", "pend_accel")
INT_STATE = ("trk_cnt", "loc_state")
BOOL_STATE = ("moving", "trk", "plan_valid", "enabled", "pend_active")
# per-vehicle parameters
FLOAT_PARAMS = ("strength", "lag", "cruise32", "default_cruise", "delta", "tau", "max_runaway", "radar_dt", "S",
                "overshoot", "kf", "min_speed_can")
INT_PARAMS = ("delay",)
BOOL_PARAMS = ("fork", "use_ff", "stopping_control")
SEGMENT_TICKS = 1000   # ticks per kernel call: each platoon's trajectory buffer (16 B a tick) stays in L2
TABLE_WIDTH = 8   # breakpoints of a gain table the kernel takes (tuples of fixed size: _row)
TABLES = ("l_bp", "l_v", "p_bp", "p_v", "kp_bp", "kp_v", "ki_bp", "ki_v", "gas_bp", "gas_v", "brake_bp", "brake_v")


@kernel
def _row(t, j):
  """Row j of a (vehicles, TABLE_WIDTH) table as a tuple (passed by value: no reference counting per call)."""
  r = t[j]
  return (r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7])


@kernel
def vehicle_ticks(j, k_from, k_to, ahead_x, ahead_v, k_engage, fs, ints, bools, fp, ip, bp, tables, delay_buf,
                  noise, acc, acc_t):
  """Vehicle j over ticks k_from..k_to-1 behind the trajectory (ahead_x, ahead_v), which it replaces by its own."""
  (x, v, a, v_raw, v_ego, a_ego, trk_v, trk_a, trk_tau, v_target, a_target, v_start, a_start, a_min, a_max,
   ctl_v_pid, ctl_gb, loc_v_pid, loc_i, loc_gb, car_cmd, pend_accel) = (
    fs[0][j], fs[1][j], fs[2][j], fs[3][j], fs[4][j], fs[5][j], fs[6][j], fs[7][j], fs[8][j], fs[9][j], fs[10][j],
    fs[11][j], fs[12][j], fs[13][j], fs[14][j], fs[15][j], fs[16][j], fs[17][j], fs[18][j], fs[19][j], fs[20][j],
    fs[21][j])
  trk_cnt, loc_state = ints[0][j], ints[1][j]
  moving, trk, plan_valid, enabled, pend_active = bools[0][j], bools[1][j], bools[2][j], bools[3][j], bools[4][j]
  (strength, lag, cruise32, default_cruise, delta, tau, max_runaway, radar_dt, S, overshoot, kf,
   min_speed_can) = (fp[0][j], fp[1][j], fp[2][j], fp[3][j], fp[4][j], fp[5][j], fp[6][j], fp[7][j], fp[8][j],
                     fp[9][j], fp[10][j], fp[11][j])
  delay = ip[0][j]
  variant = "fork" if bp[0][j] else "paper"
  use_ff, stopping_control = bp[1][j], bp[2][j]
  l_bp, l_v, p_bp, p_v = _row(tables[0], j), _row(tables[1], j), _row(tables[2], j), _row(tables[3], j)
  kp, ki = (_row(tables[4], j), _row(tables[5], j)), (_row(tables[6], j), _row(tables[7], j))
  gas, brake = (_row(tables[8], j), _row(tables[9], j)), (_row(tables[10], j), _row(tables[11], j))
  drops, d_noise, v_noise = noise
  has_noise = drops.shape[0] > 0
  a_v_k0, a_v_k1, a_v_max, a_v_min, a_v_min_tail, a_gap_min, a_tg_min, a_diverged, a_v_last = acc
  m_v_k0, m_v_k1, m_v_max, m_v_min, m_v_min_tail, m_gap_min, m_tg_min, m_diverged = (
    a_v_k0[j], a_v_k1[j], a_v_max[j], a_v_min[j], a_v_min_tail[j], a_gap_min[j], a_tg_min[j], a_diverged[j])
  t0, k0, t_end = acc_t[0][j], acc_t[1][j], acc_t[2][j]
  buf = delay_buf[j]
  m = len(buf)
  w_at, r_at = k_from % m, (k_from - delay) % m   # the delay line's write and read slots: k % m, (k - delay) % m
  plan_t = round((k_from - k_from % RADAR_PERIOD) * DT_CTRL * 1e9) / 1e9   # the latest plan's logMonoTime, s
  for k in range(k_from, k_to):
    t = k * DT_CTRL
    cruise = k >= k_engage
    # the vehicle ahead, as it is at the tick's start; then this one's, for the vehicle behind
    x_ahead, v_ahead = ahead_x[k - k_from], ahead_v[k - k_from]
    ahead_x[k - k_from], ahead_v[k - k_from] = x, v
    gap = x_ahead - VEHICLE_LENGTH_M - x
    m_v_k0, m_v_k1, m_v_max, m_v_min, m_v_min_tail, m_gap_min, m_tg_min, m_diverged = metric_step(
      k, v, gap, t0, k0, t_end, m_v_k0, m_v_k1, m_v_max, m_v_min, m_v_min_tail, m_gap_min, m_tg_min, m_diverged)
    # car frames: WHEEL_SPEEDS at 50 Hz; card's carState (Float32 fields)
    if k % WHEEL_PERIOD == 0:
      w = quantize(minimum(maximum(v, 0.0) * MS_TO_KPH, WHEEL_SPEED_MAX_KPH), WHEEL_FACTOR, WHEEL_OFFSET) * KPH_TO_MS
      v_raw = wheel_speed_mean(w, w, w, w)
      moving = v > STANDSTILL_MOVING_MPS
    v_ego, a_ego = speed_filter(v_ego, a_ego, v_raw)
    v_ego32, a_ego32 = f32(v_ego), f32(a_ego)
    standstill = not moving and v_raw < STANDSTILL_SPEED
    scan = k % RADAR_PERIOD == 0
    if scan:
      # radard: the scan from the states at the tick's start
      d, v_rel = gap, v_ahead - v
      seen = True
      if has_noise:
        seen = not drops[k // RADAR_PERIOD, j]
        d, v_rel = d + d_noise[k // RADAR_PERIOD, j], v_rel + v_noise[k // RADAR_PERIOD, j]
      seen = seen and d >= 0.0 and d <= MAX_RANGE_M
      d_q = quantize(where(seen, d, 0.0), DIST_FACTOR, DIST_OFFSET)
      v_q = quantize(clip(where(seen, v_rel, 0.0), SPEED_MIN, SPEED_MAX), SPEED_FACTOR, SPEED_OFFSET)
      point = seen and d_q >= 0.0 and d_q <= MAX_RANGE_M and abs(v_q) <= MAX_REL_SPEED
      v_lead_raw = v_ego32 + v_q
      trk_v, trk_a, trk_cnt, trk_tau = track_step(trk_v, trk_a, trk_cnt, trk_tau, v_lead_raw, not trk)
      trk = point
      d_rel = f32(d_q) if point else 0.0
      v_lead = f32(v_lead_raw) if point else 0.0
      a_lead = f32(trk_a) if point else 0.0
      # plannerd: finite inputs, or its safe state
      ok = isfinite(v_ego32) and isfinite(a_ego32) and isfinite(d_rel) and isfinite(v_lead) and isfinite(a_lead)
      vE, aE = (v_ego32, a_ego32) if ok else (0.0, 0.0)
      if not ok:
        d_rel, v_lead, a_lead = 0.0, 0.0, 0.0
      v_ref = vE
      if k > 0:
        v_ref = ctl_v_pid if isfinite(ctl_v_pid) else vE
      cruise_speed = cruise32 if cruise else 0.0
      plan = linear_acc_update(variant, vE, v_ref, cruise_speed, d_rel, v_lead, a_lead, point, delta, tau, l_bp, l_v,
                               p_bp, p_v, max_runaway, default_cruise, radar_dt)
      v_safe = v_ego32 if isfinite(v_ego32) else 0.0
      v_target = f32(plan[0]) if ok else v_safe
      a_target = f32(plan[1]) if ok else 0.0
      v_start = f32(plan[2]) if ok else 0.0
      a_start = f32(plan[3]) if ok else 0.0
      a_min = f32(plan[4]) if ok else 0.0
      a_max = f32(plan[5]) if ok else 0.0
      plan_valid = ok
      plan_t = round(t * 1e9) / 1e9
    # controlsd, with the plan's age from its logMonoTime
    plan_age = t - plan_t
    fault = not plan_valid or not isfinite(v_ego32) or not isfinite(a_ego32)
    enabled = (enabled or k == k_engage) and cruise and not fault
    v_in = v_ego32 if isfinite(v_ego32) else 0.0
    out = long_control_step(loc_state, loc_v_pid, loc_i, loc_gb, enabled, v_in, False, False, standstill, False,
                            v_target, a_target, v_start, a_start, a_min, a_max, plan_age, False, use_ff,
                            stopping_control, S, overshoot, kp, ki, kf, gas, brake, min_speed_can)
    loc_gb, _, _, loc_i, _, loc_v_pid, _, loc_state = out
    ctl_v_pid, ctl_gb = f32(loc_v_pid), f32(loc_gb)
    # card: CarController at 50 Hz; the car hears last tick's ACC_CONTROL (through the panda) now
    if k > READY_TICK and (k - 1 - READY_TICK) % ACC_PERIOD == 0:
      car_cmd = pend_accel if pend_active else 0.0
    if k >= READY_TICK and (k - READY_TICK) % ACC_PERIOD == 0:
      pend_active = enabled
      gb_sent = ctl_gb if enabled else 0.0
      pend_accel = quantize(gb_to_accel_command(gb_sent), ACCEL_FACTOR, ACCEL_OFFSET)
    # the car's powertrain and motion
    buf[w_at] = strength * car_cmd
    x, v, a = motion_step(x, v, actuator_step(a, buf[r_at], lag))
    w_at, r_at = w_at + 1 if w_at + 1 < m else 0, r_at + 1 if r_at + 1 < m else 0
  (fs[0][j], fs[1][j], fs[2][j], fs[3][j], fs[4][j], fs[5][j], fs[6][j], fs[7][j], fs[8][j], fs[9][j], fs[10][j],
   fs[11][j], fs[12][j], fs[13][j], fs[14][j], fs[15][j], fs[16][j], fs[17][j], fs[18][j], fs[19][j], fs[20][j],
   fs[21][j]) = (x, v, a, v_raw, v_ego, a_ego, trk_v, trk_a, trk_tau, v_target, a_target, v_start, a_start, a_min,
                 a_max, ctl_v_pid, ctl_gb, loc_v_pid, loc_i, loc_gb, car_cmd, pend_accel)
  ints[0][j], ints[1][j] = trk_cnt, loc_state
  bools[0][j], bools[1][j], bools[2][j], bools[3][j], bools[4][j] = moving, trk, plan_valid, enabled, pend_active
  (a_v_k0[j], a_v_k1[j], a_v_max[j], a_v_min[j], a_v_min_tail[j], a_gap_min[j], a_tg_min[j],
   a_diverged[j]) = m_v_k0, m_v_k1, m_v_max, m_v_min, m_v_min_tail, m_gap_min, m_tg_min, m_diverged
  a_v_last[j] = v   # as the NumPy accumulator holds it: the state after the last tick


@kernel(parallel=True)
def run_linear(k_from, k_to, starts, lead_x, lead_v, lead_of, k_engage, fs, ints, bools, fp, ip, bp, tables,
               delay_buf, noise, acc, acc_t, lead_acc, lead_acc_t):
  """Ticks k_from..k_to-1 of every platoon; the state arrays (fs, ints, bools, delay_buf) and the metric
  accumulators (acc, lead_acc) are updated in place. noise: (drop, d, v) per scan and vehicle, or empty.

  Per platoon, one vehicle at a time over all the ticks (its state in registers): the trajectory of the vehicle
  ahead at each tick's start is a buffer the vehicle reads and then overwrites with its own, for the next."""
  l_v_k0, l_v_k1, l_v_max, l_v_min, l_v_min_tail, l_gap_min, l_tg_min, l_diverged, l_v_last = lead_acc
  l_t0, l_k0, l_t_end = lead_acc_t
  for b in prange(len(starts) - 1):
    u = lead_of[b]
    ahead_x, ahead_v = np.empty(k_to - k_from), np.empty(k_to - k_from)
    for k in range(k_from, k_to):
      ahead_x[k - k_from], ahead_v[k - k_from] = lead_x[k, u], lead_v[k, u]
      (l_v_k0[b], l_v_k1[b], l_v_max[b], l_v_min[b], l_v_min_tail[b], l_gap_min[b], l_tg_min[b],
       l_diverged[b]) = metric_step(k, lead_v[k, u], math.inf, l_t0[b], l_k0[b], l_t_end[b], l_v_k0[b], l_v_k1[b],
                                    l_v_max[b], l_v_min[b], l_v_min_tail[b], l_gap_min[b], l_tg_min[b],
                                    l_diverged[b])
      l_v_last[b] = lead_v[k, u]
    for j in range(starts[b], starts[b + 1]):
      vehicle_ticks(j, k_from, k_to, ahead_x, ahead_v, k_engage[b], fs, ints, bools, fp, ip, bp, tables, delay_buf,
                    noise, acc, acc_t)


def new_state(n: int, max_delay: int) -> tuple:
  """The kernel's state arrays for n vehicles at rest before the first tick (positions set by the caller)."""
  fs = tuple(np.zeros(n) for _ in FLOAT_STATE)
  fs[FLOAT_STATE.index("trk_tau")][:] = LEAD_ACCEL_TAU
  ints = tuple(np.zeros(n, np.int64) for _ in INT_STATE)
  ints[INT_STATE.index("loc_state")][:] = OFF
  bools = tuple(np.zeros(n, np.bool_) for _ in BOOL_STATE)
  return fs, ints, bools, np.zeros((n, max_delay + 1))


def _table(rows: list[list[float]]) -> np.ndarray:
  """One gain table per vehicle as a (vehicles, TABLE_WIDTH) array, padded as StackedParams pads (changing
  nothing: the last value repeated)."""
  return np.array([r + [r[-1]] * (TABLE_WIDTH - len(r)) for r in rows])


def _bp_table(rows: list[list[float]]) -> np.ndarray:
  """Breakpoints padded beyond the last (1 apart), where the padded values make a flat segment."""
  return np.array([r + [r[-1] + j + 1 for j in range(TABLE_WIDTH - len(r))] for r in rows])


def vehicle_params(cps: list) -> tuple:
  """(floats without strength and lag, bools, tables) for the kernel: a value (table row) per vehicle."""
  n = len(cps)
  unique = {id(cp): cp for cp in cps}
  one = {key: _one_params(cp) for key, cp in unique.items()}
  rows = [one[id(cp)] for cp in cps]
  fp = tuple(np.array([r[0][name] for r in rows], float) for name in FLOAT_PARAMS if name not in ("strength", "lag"))
  bp = tuple(np.array([r[1][name] for r in rows], np.bool_) for name in BOOL_PARAMS)
  tables = tuple((_bp_table if name.endswith("_bp") else _table)([r[2][name] for r in rows]) for name in TABLES)
  assert all(len(t) == n for t in tables)
  return fp, bp, tables


def _one_params(cp) -> tuple[dict, dict, dict]:
  pp, tuning = cp.plannerParams, cp.longitudinalTuning
  floats = {"cruise32": f32(pp.cruiseSpeed), "default_cruise": pp.cruiseSpeed, "delta": pp.jamDistance,
            "tau": pp.linearTimeHeadway, "max_runaway": pp.maxRunawaySpeed, "radar_dt": cp.radarTimeStep,
            "S": cp.computeGbScale, "overshoot": tuning.overshootAllowance, "kf": tuning.kf,
            "min_speed_can": cp.minSpeedCan}
  bools = {"fork": str(pp.linearVariant) == "fork", "use_ff": str(cp.controller) == "pif",
           "stopping_control": bool(cp.stoppingControl)}
  tables = {"l_bp": pp.linearKBP, "l_v": pp.linearKV, "p_bp": pp.linearPBP, "p_v": pp.linearPV,
            "kp_bp": tuning.kpBP, "kp_v": tuning.kpV, "ki_bp": tuning.kiBP, "ki_v": tuning.kiV,
            "gas_bp": cp.gasMaxBP, "gas_v": cp.gasMaxV, "brake_bp": cp.brakeMaxBP, "brake_v": cp.brakeMaxV}
  return {k: float(v) for k, v in floats.items()}, bools, {k: list(map(float, v)) for k, v in tables.items()}


def uncovered(cp) -> str | None:
  """Why the kernel cannot run this vehicle (its CarParams), or None."""
  if str(cp.planner) != "linear":
    return f"planner {cp.planner}"
  long = next((name for name, table in _one_params(cp)[2].items() if len(table) > TABLE_WIDTH), None)
  return f"a gain table of more than {TABLE_WIDTH} breakpoints ({long})" if long else None


def run_chunk_compiled(chunk, acc, lead_acc) -> None:
  """Every tick of `chunk` (an engine.Chunk at tick 0: its initial states, leads, actuators, noise) through the
  kernel, accumulating the metrics into acc / lead_acc (run.Accumulator). The chunk's states end at the last tick."""
  L = chunk.L
  why = next((w for w in map(uncovered, {id(cp): cp for cp in L.car_params}.values()) if w), None)
  if why:
    raise ValueError(f"the compiled kernel does not cover {why}")
  fs, ints, bools, delay_buf = new_state(L.n, chunk.max_delay)
  for name, arr in (("x", chunk.X), ("v", chunk.V), ("a", chunk.A)):
    fs[FLOAT_STATE.index(name)][:] = arr
  fp, bp, tables = vehicle_params(L.car_params)
  fp = (np.ascontiguousarray(chunk.strength, float), np.ascontiguousarray(chunk.lag, float)) + fp
  ip = (np.ascontiguousarray(chunk.delay, np.int64),)
  sizes = np.bincount(L.platoon, minlength=len(L.members))
  starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
  noise = chunk.noise if chunk.noise is not None else (np.zeros((0, L.n), np.bool_), np.zeros((0, L.n)),
                                                        np.zeros((0, L.n)))
  acc_t = (acc.t0.astype(float), acc.k0.astype(np.int64), acc.t_end.astype(float))
  lead_t = (lead_acc.t0.astype(float), lead_acc.k0.astype(np.int64), lead_acc.t_end.astype(float))
  lead_of, k_engage = chunk.lead_of.astype(np.int64), chunk.k_engage.astype(np.int64)
  for k_from in range(0, chunk.n_ticks, SEGMENT_TICKS):   # trajectory buffers that stay in the core's cache
    run_linear(k_from, min(k_from + SEGMENT_TICKS, chunk.n_ticks), starts, chunk.lead_x, chunk.lead_v, lead_of,
               k_engage, fs, ints, bools, fp, ip, bp, tables, delay_buf, noise, acc.arrays(), acc_t,
               lead_acc.arrays(), lead_t)
  chunk.X[:], chunk.V[:], chunk.A[:] = (fs[FLOAT_STATE.index(name)] for name in ("x", "v", "a"))
  chunk.k = chunk.n_ticks
