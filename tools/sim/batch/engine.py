"""One chunk of a batch: P platoons, N vehicles, every 10 ms, as arrays.

The tick is the lockstep tick (tools/sim/lockstep.py, the registry's TICK_ORDER) with the CAN path's effects
reproduced instead of frames built and parsed:
  car frames   WHEEL_SPEEDS at 50 Hz (even ticks): each wheel quantized to the DBC's factor (0.01 km/h) as the
               packer rounds and the parser decodes (SignalSpec.quantize), WHEELS_MOVING with it; the radar's
               scan at 20 Hz (ticks 0, 5, ...) from the states at the tick's start: LONG_DIST, REL_SPEED,
               REL_ACCEL clipped and quantized to their factors, seen when 0 <= gap <= 250 m and plausible;
  card         vEgoRaw = the mean of the decoded wheels, card's v_ego/a_ego filter (speed_filter, its reset
               rule) every tick, carState in float32 (every message field is Float32: each crossing rounds);
  radard       on scan ticks: track_step (its Kalman filter, aLeadTau), a lead that disappears is forgotten;
  plannerd     on scan ticks, the group's planner object (LinearAccPlanner, IdmPlanner, MpcPlanner: the same
               classes, on arrays), with controlsState.vPid of the previous tick; the plan's logMonoTime;
  controlsd    every tick: engagement, the plan-invalid / non-finite faults, LongControl (Alg. 1 / 2, PI/PIF,
               compute_gb) with plan_age from the plan's logMonoTime;
  card         CarController every tick from READY_TICK: ACC_CONTROL on every second tick (50 Hz), gb ->
               ACCEL_COMMAND (hondacan.gb_to_accel_command) quantized; the panda forwards it at the next tick
               and the car hears it then (the safety model allows it: engaged only after it allows controls);
  car          the command (a gain, the delay line, the first-order lag: actuator_step) and the motion
               (motion_step), then the lead takes its scenario's next speed.
Start-up and engagement happen at the ticks the lockstep stack goes through them (members.READY_TICK,
members.engage_tick). Conditions the simulator never produces (brake, gas, main off, stale CAN or plan) are not
modelled; a member whose states turn non-finite keeps running (flagged diverged) and disengages on its invalid
plan as controlsd would.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from opendbc.can.dbc import load_dbc
from selfdrive.car.honda.carstate import KPH_TO_MS, STANDSTILL_SPEED, speed_filter, wheel_speed_mean
from selfdrive.car.honda.hondacan import gb_to_accel_command
from selfdrive.car.honda.radar_interface import MAX_RANGE_M, MAX_REL_SPEED
from selfdrive.car.honda.values import CAR, DBC, RADAR_DBC
from selfdrive.common.numeric import f32
from selfdrive.common.realtime import DT_CTRL
from selfdrive.controls.lib.longcontrol import LongControl
from selfdrive.controls.lib.planners import make_planner
from selfdrive.controls.radard import LEAD_ACCEL_TAU, track_step
from tools.sim.batch.members import READY_TICK, Layout, StackedParams, config_key, engage_tick, group_key
from tools.sim.civic_can import MS_TO_KPH, PERIODS
from tools.sim.simulated_civic import RADAR_PERIOD, VEHICLE_LENGTH_M, actuator_step, motion_step
from tools.sim.switches import NO_PLAN_ACCEL_LIMITS, WIDE_PLAN_LIMITS

ACC_PERIOD = 2           # CarController: ACC_CONTROL every second frame
WHEEL_SPEED_MAX_KPH = 250.0
STANDSTILL_MOVING_MPS = 0.01   # the car's WHEELS_MOVING threshold

_civic = load_dbc(DBC[CAR.HONDA_CIVIC_BOSCH_2019])
_radar = load_dbc(RADAR_DBC)
WHEEL_SIG = _civic.message("WHEEL_SPEEDS").signal("WHEEL_SPEED_FL")   # all four wheels share factor and range
ACCEL_SIG = _civic.message("ACC_CONTROL").signal("ACCEL_COMMAND")
_track = _radar.message("LEAD_TRACK_0")
DIST_SIG, SPEED_SIG = _track.signal("LONG_DIST"), _track.signal("REL_SPEED")   # REL_ACCEL: read by no planner
assert all(_civic.message("WHEEL_SPEEDS").signal(f"WHEEL_SPEED_{w}").factor == WHEEL_SIG.factor
           for w in ("FR", "RL", "RR")), "the batch engine quantizes all four wheels alike"


# the lockstep trace fields (tools/sim/lockstep.py TRACE_FIELDS) the engine records, by name
TRACE_KEYS = ("x", "v", "a", "gap", "v_lead", "v_target", "a_target", "v_start", "a_start", "v_pid", "a_pid",
              "p", "i", "f", "control", "gb", "state", "enabled", "accel_command", "plan_t", "a_min", "a_max")


@dataclass
class Group:
  """The vehicles that share code paths (planner kind, controller, variants): one LongControl and one planner
  object over their arrays. idx: their indices, None when the group is the whole chunk (views, no copies)."""
  idx_all: np.ndarray
  CP: StackedParams
  whole: bool
  mpc_solver: str = "auto"
  LoC: LongControl = field(init=False)
  planner: object = field(init=False)

  def __post_init__(self):
    self.idx = None if self.whole else self.idx_all
    self.LoC = LongControl(self.CP)
    self.planner = make_planner(self.CP, self.mpc_solver)
    self.cruise_speed = f32(np.broadcast_to(np.asarray(self.CP.plannerParams.cruiseSpeed, float), self.idx_all.shape))
    self.is_mpc = str(self.CP.planner) == "mpc"

  def take(self, a):
    return a if self.idx is None else a[self.idx]


class Chunk:
  """`layout`'s platoons from t = 0 for n_ticks ticks. step() runs one tick; the public arrays are the state."""

  def __init__(self, layout: Layout, lead_profiles: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
               n_ticks: int, mpc_solver: str = "auto", record: bool = False, noise: tuple | None = None):
    self.L, n, P = layout, layout.n, len(layout.members)
    self.n_ticks, self.k = n_ticks, 0
    # the leads at each tick's start: (n_ticks, U) for the U distinct profiles, lead_of[b] = platoon b's
    unique = {id(p): p for p in lead_profiles}
    order = {key: u for u, key in enumerate(unique)}
    self.lead_of = np.array([order[id(p)] for p in lead_profiles], int)
    self.lead_x, self.lead_v, self.lead_a = (np.stack([p[c] for p in unique.values()], axis=1) for c in range(3))
    # states: cars 0..N-1, then the leads N..N+P-1 (the radar of follower 1 looks there)
    self.XE, self.VE, self.AE = np.zeros(n + P), np.zeros(n + P), np.zeros(n + P)
    self.XE[n:], self.VE[n:], self.AE[n:] = self.lead_state(0)
    j, gaps = 0, {}
    for b, m in enumerate(layout.members):   # as Road.add_car: each car behind the one before, at the lead's speed
      ahead_x = self.XE[n + b]
      v_lead0 = float(self.VE[n + b])
      for i, cfg in enumerate(m.followers):
        key = (config_key(cfg), v_lead0)
        if m.initial_gaps_m is None and key not in gaps:
          gaps[key] = cfg.equilibrium_gap(v_lead0)
        gap = m.initial_gaps_m[i] if m.initial_gaps_m is not None else gaps[key]
        self.XE[j] = ahead_x - VEHICLE_LENGTH_M - gap
        self.VE[j] = m.initial_speeds_mps[i] if m.initial_speeds_mps is not None else v_lead0
        ahead_x = self.XE[j]
        j += 1
    self.X, self.V, self.A = self.XE[:n], self.VE[:n], self.AE[:n]
    self.strength, self.lag, self.delay = layout.actuator_arrays()
    self.any_lag = bool(np.any(self.lag > 0))
    self.max_delay = int(self.delay.max()) if n else 0
    self.delay_buf = np.zeros((n, self.max_delay + 1)) if self.max_delay else None
    self.k_engage = np.array([engage_tick(layout.members[b].engage_at_s) for b in layout.platoon], int)
    # car side
    self.car_cmd = np.zeros(n)               # ACCEL_COMMAND the car accepted (0 while not engaged)
    self.car_engaged = np.zeros(n, bool)
    self.pending = None                      # (active, accel) of the ACC_CONTROL sent this tick, heard next tick
    self.v_raw = np.zeros(n)                 # card: vEgoRaw from the last WHEEL_SPEEDS
    self.moving = np.zeros(n, bool)          # STANDSTILL.WHEELS_MOVING
    self.v_ego, self.a_ego = np.zeros(n), np.zeros(n)   # card's filter
    # radard
    self.trk = np.zeros(n, bool)
    self.trk_v, self.trk_a, self.trk_tau = np.zeros(n), np.zeros(n), np.full(n, LEAD_ACCEL_TAU)
    self.trk_cnt = np.zeros(n, int)
    # the latest plan (Float32 fields) and controlsState
    self.plan = {k: np.zeros(n) for k in ("vTarget", "aTarget", "vStart", "aStart", "aTargetMin", "aTargetMax")}
    self.plan_valid = np.zeros(n, bool)
    # the sim switch no-plan-accel-limits: those vehicles' published plan limits (tools/sim/switches.py)
    self.wide_plan_limits = np.array([NO_PLAN_ACCEL_LIMITS in c.switches for c in layout.configs], bool)
    self.plan_ns = 0
    self.ctl = {k: np.zeros(n) for k in ("vPid", "aPid", "p", "i", "f", "control", "gb")}
    self.ctl_state = np.zeros(n, int)
    self.enabled = np.zeros(n, bool)
    self.noise = noise
    # groups
    cps = layout.car_params
    keys = [group_key(cp) for cp in cps]
    self.groups = []
    for key in dict.fromkeys(keys):
      idx = np.flatnonzero([k == key for k in keys])
      self.groups.append(Group(idx, StackedParams([cps[i] for i in idx]), len(idx) == n, mpc_solver))
    self.record = record
    self.trace = {k: np.empty((n_ticks, n), dtype=bool if k == "enabled" else int if k == "state" else float)
                  for k in TRACE_KEYS} if record else None

  # --- the tick ---------------------------------------------------------------------------------------------
  def step(self) -> None:
    k, n, t = self.k, self.L.n, self.k * DT_CTRL
    X, V, A = self.X, self.V, self.A
    if k % PERIODS["WHEEL_SPEEDS"] == 0:
      kph = np.minimum(np.maximum(V, 0.0) * MS_TO_KPH, WHEEL_SPEED_MAX_KPH)
      w = WHEEL_SIG.quantize(kph) * KPH_TO_MS
      self.v_raw = wheel_speed_mean(w, w, w, w)
      self.moving = V > STANDSTILL_MOVING_MPS
    # card: carState
    self.v_ego, self.a_ego = speed_filter(self.v_ego, self.a_ego, self.v_raw)
    v_ego32, a_ego32 = f32(self.v_ego), f32(self.a_ego)
    standstill = ~self.moving & (self.v_raw < STANDSTILL_SPEED)
    cruise = k >= self.k_engage
    scan = k % RADAR_PERIOD == 0
    if scan:
      lead = self._radard(k, v_ego32)
      for g in self.groups:
        self._plannerd(g, t, v_ego32, a_ego32, cruise, lead)
      self.plan_ns = int(round(t * 1e9))
    # controlsd
    plan_age = t - self.plan_ns / 1e9
    fault = ~self.plan_valid | ~np.isfinite(v_ego32) | ~np.isfinite(a_ego32)
    self.enabled = (self.enabled | (k == self.k_engage)) & cruise & ~fault
    v_in = np.where(np.isfinite(v_ego32), v_ego32, 0.0)
    for g in self.groups:
      self._controlsd(g, v_in, standstill, plan_age)
    # card: CarController (the frame reaches the car at the next tick, through the panda)
    heard, self.pending = self.pending, None
    if k >= READY_TICK and (k - READY_TICK) % ACC_PERIOD == 0:
      active = self.enabled.copy()
      self.pending = (active, ACCEL_SIG.quantize(gb_to_accel_command(np.where(active, self.ctl["gb"], 0.0))))
    if heard is not None:
      self.car_engaged = heard[0]
      self.car_cmd = np.where(heard[0], heard[1], 0.0)
    if self.record:
      self._record(k)
    # the car's powertrain and motion, then the leads
    a_des = self.strength * self.car_cmd
    if self.delay_buf is not None:
      self.delay_buf[:, k % (self.max_delay + 1)] = a_des
      a_des = self.delay_buf[np.arange(n), (k - self.delay) % (self.max_delay + 1)]   # 0 until written
    if self.any_lag:
      a_des = actuator_step(A, a_des, self.lag)
    X[:], V[:], A[:] = motion_step(X, V, a_des)
    self.k = k + 1
    if self.k < self.n_ticks:
      self.XE[n:], self.VE[n:], self.AE[n:] = self.lead_state(self.k)

  def lead_state(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, v, a) of every platoon's lead at the start of tick k."""
    u = self.lead_of
    return self.lead_x[k, u], self.lead_v[k, u], self.lead_a[k, u]

  def gap(self) -> np.ndarray:
    """Bumper to bumper to the vehicle ahead, now."""
    return self.XE[self.L.ahead] - VEHICLE_LENGTH_M - self.X

  def _radard(self, k: int, v_ego32: np.ndarray) -> SimpleNamespace:
    ahead = self.L.ahead
    d = self.XE[ahead] - VEHICLE_LENGTH_M - self.X
    v_rel = self.VE[ahead] - self.V
    seen = np.ones(self.L.n, bool)
    if self.noise is not None:
      drop, dn, vn = (draws[k // RADAR_PERIOD] for draws in self.noise)
      seen &= ~drop
      d, v_rel = d + dn, v_rel + vn
    seen &= (d >= 0.0) & (d <= MAX_RANGE_M)
    with np.errstate(invalid="ignore"):
      d_q = DIST_SIG.quantize(np.where(seen, d, 0.0))
      v_q = SPEED_SIG.quantize(np.clip(np.where(seen, v_rel, 0.0), SPEED_SIG.minimum, SPEED_SIG.maximum))
    point = seen & (d_q >= 0.0) & (d_q <= MAX_RANGE_M) & (np.abs(v_q) <= MAX_REL_SPEED)
    v_lead = v_ego32 + v_q
    self.trk_v, self.trk_a, self.trk_cnt, self.trk_tau = track_step(self.trk_v, self.trk_a, self.trk_cnt,
                                                                    self.trk_tau, v_lead, ~self.trk)
    self.trk = point
    zero = np.zeros(self.L.n)
    return SimpleNamespace(status=point, dRel=np.where(point, f32(d_q), zero),
                           vLead=np.where(point, f32(v_lead), zero), aLeadK=np.where(point, f32(self.trk_a), zero),
                           aLeadTau=np.where(point, f32(self.trk_tau), zero))

  def _plannerd(self, g: Group, t: float, v_ego32, a_ego32, cruise, lead) -> None:
    take = g.take
    vE, aE = take(v_ego32), take(a_ego32)
    ld = SimpleNamespace(**{k: take(v) for k, v in vars(lead).items()})
    ok = np.isfinite(vE) & np.isfinite(aE) & np.isfinite(ld.dRel) & np.isfinite(ld.vLead) & np.isfinite(ld.aLeadK)
    all_ok = bool(ok.all())
    if not all_ok:   # plannerd's safe state for these; the planner sees finite stand-ins
      vE, aE = np.where(ok, vE, 0.0), np.where(ok, aE, 0.0)
      for key in ("dRel", "vLead", "aLeadK"):
        setattr(ld, key, np.where(ok, getattr(ld, key), 0.0))
    en = take(cruise)
    cruise_state = SimpleNamespace(enabled=en, speed=np.where(en, g.cruise_speed, 0.0))
    cs = SimpleNamespace(vEgo=vE, aEgo=aE, cruiseState=cruise_state)
    v_pid = None
    if self.k > 0:
      vp = take(self.ctl["vPid"])
      v_pid = np.where(np.isfinite(vp), vp, vE)
    kwargs = {"rows": np.flatnonzero(ok)} if g.is_mpc and not all_ok else {}
    plan = g.planner.update(cs, ld, t, v_pid, **kwargs)
    out = {"vTarget": plan.v_target, "aTarget": plan.a_target, "vStart": plan.v_start, "aStart": plan.a_start,
           "aTargetMin": plan.a_min, "aTargetMax": plan.a_max}
    valid = np.broadcast_to(np.asarray(plan.valid, bool), ok.shape) & ok
    v_safe = np.where(np.isfinite(take(v_ego32)), take(v_ego32), 0.0)
    sel = slice(None) if g.idx is None else g.idx
    for key, val in out.items():
      val = f32(np.broadcast_to(np.asarray(val, float), ok.shape))
      if not all_ok:
        val = np.where(ok, val, v_safe if key == "vTarget" else 0.0)
      self.plan[key][sel] = val
    wide = self.wide_plan_limits[sel]
    if wide.any():   # as the lockstep wrapper: after plannerd's step (its safe state included)
      for key, limit in zip(("aTargetMin", "aTargetMax"), WIDE_PLAN_LIMITS):
        self.plan[key][sel] = np.where(wide, f32(limit), self.plan[key][sel])
    self.plan_valid[sel] = valid

  def _controlsd(self, g: Group, v_in, standstill, plan_age: float) -> None:
    take, p = g.take, self.plan
    false = np.zeros(len(g.idx_all), bool)
    out = g.LoC.update(take(self.enabled), take(v_in), false, false, take(standstill), false, take(p["vTarget"]),
                       take(p["aTarget"]), take(p["vStart"]), take(p["aStart"]), take(p["aTargetMin"]),
                       take(p["aTargetMax"]), plan_age)
    sel = slice(None) if g.idx is None else g.idx
    shape = (len(g.idx_all),)
    for key, val in (("vPid", out.v_pid), ("aPid", out.a_pid), ("p", out.p), ("i", out.i), ("f", out.f),
                     ("control", out.control), ("gb", out.gb)):
      self.ctl[key][sel] = f32(np.broadcast_to(np.asarray(val, float), shape))
    self.ctl_state[sel] = np.broadcast_to(np.asarray(out.state), shape)

  def _record(self, k: int) -> None:
    tr, p, c = self.trace, self.plan, self.ctl
    tr["x"][k], tr["v"][k], tr["a"][k] = self.X, self.V, self.A
    tr["gap"][k] = self.gap()
    tr["v_lead"][k] = self.VE[self.L.ahead]
    tr["accel_command"][k] = self.car_cmd
    for key, src in (("v_target", p["vTarget"]), ("a_target", p["aTarget"]), ("v_start", p["vStart"]),
                     ("a_start", p["aStart"]), ("a_min", p["aTargetMin"]), ("a_max", p["aTargetMax"]),
                     ("v_pid", c["vPid"]), ("a_pid", c["aPid"]), ("p", c["p"]), ("i", c["i"]), ("f", c["f"]),
                     ("control", c["control"]), ("gb", c["gb"])):
      tr[key][k] = src
    tr["state"][k] = self.ctl_state
    tr["enabled"][k] = self.enabled
    tr["plan_t"][k] = self.plan_ns / 1e9
