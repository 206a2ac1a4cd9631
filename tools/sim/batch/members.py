"""What one member of a batch is, how it is checked, and its CarParams stacked into arrays.

A member is one platoon: a scenario lead (its own scenario object and parameters), its followers (each a
lockstep VehicleConfig: planner, preset, CarParams overrides, actuator strength / lag / delay, radar noise),
a seed for its radar noise, the engagement time, and optionally each follower's initial gap and speed
(default: the planner's equilibrium gap at the lead's initial speed, as the lockstep platoon starts).

Every member is checked before anything runs; an invalid one is a ValueError naming the member, the follower
and the field (`member 3, follower 2: actuator_lag: -1 ...; expected >= 0`).

StackedParams stacks the CarParams of many vehicles for the step classes' numeric code (LongControl, the
planners): a number is a float when every vehicle has the same value, else an array with one value per
vehicle; a gain table is a list when every vehicle has the same table, else a 2-D array with one padded row
per vehicle (numeric.table/interp); text and booleans must agree (they choose code paths: the batch engine
groups vehicles by them).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from selfdrive.car.disable_ecu import QUIET_BATCHES
from selfdrive.car.interfaces import get_field
from selfdrive.common.realtime import DT_CTRL
from tools.sim import switches as sim_switches
from tools.sim.civic_can import PERIODS
from tools.sim.lockstep import ENGAGE_AT_S, VehicleConfig
from tools.sim.simulated_civic import ButtonPress, delay_ticks

# The start-up, as the lockstep stack goes through it: card's UDS request (tick 0) reaches the radar at tick 1,
# which is silent from then on; card counts QUIET_BATCHES quiet CAN batches (ticks 1..QUIET_BATCHES), is ready
# at tick QUIET_BATCHES and publishes CarParams, and pandad arms the car's safety mode one tick later. From
# READY_TICK on CarController runs once a tick, so ACC_CONTROL goes out on ticks READY_TICK + 2 n.
READY_TICK = QUIET_BATCHES
ARMED_TICK = READY_TICK + 1
MAX_DELAY_S = 5.0
MAX_LAG_S = 10.0
MAX_STRENGTH = 10.0


@dataclass
class PlatoonMember:
  scenario: object                       # tools/sim/scenarios: anything with speed(t) and disturbance_end
  followers: list[VehicleConfig]
  seed: int = 0                          # radar noise of follower i draws from seed * 1000 + i
  engage_at_s: float = ENGAGE_AT_S       # the driver presses SET then
  initial_gaps_m: list[float] | None = None     # per follower, bumper to bumper (default: equilibrium)
  initial_speeds_mps: list[float] | None = None  # per follower (default: the lead's initial speed)
  name: str = ""


def engage_tick(engage_at_s: float) -> int:
  """The 10 ms tick at which card sees SET released (SCM_BUTTONS at 25 Hz carries the button), i.e. the tick
  card, the panda's safety model and controlsd all engage."""
  press, period = ButtonPress(engage_at_s), PERIODS["SCM_BUTTONS"]
  seen = False
  last = int((press.t + press.hold_s) / DT_CTRL) + 2 * period
  for k in range(max(int(press.t / DT_CTRL) - period, 0) // period * period, last + 1, period):
    held = press.held(k * DT_CTRL)
    if seen and not held:
      return k
    seen = seen or held
  raise ValueError(f"a SET press at {engage_at_s} s is never seen on SCM_BUTTONS")


def _number(where: str, value, lo: float, hi: float, lo_open: bool = False) -> float:
  ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and \
      (value > lo if lo_open else value >= lo) and value <= hi
  if not ok:
    raise ValueError(f"{where}: {value!r}; expected a finite number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
  return float(value)


def config_key(cfg: VehicleConfig) -> str:
  return json.dumps([cfg.planner, cfg.preset, cfg.overrides], sort_keys=True, default=repr)


def check_member(m: int, member: PlatoonMember, cache: dict | None = None) -> list:
  """The CarParams of every follower, or ValueError naming member `m` (1-based), follower and field. `cache`:
  CarParams already built, by configuration (a sweep's members share most of them: one object each)."""
  cache = {} if cache is None else cache
  where = f"member {m}"
  if not isinstance(member.followers, list) or not member.followers:
    raise ValueError(f"{where}: followers: expected a non-empty list of VehicleConfig")
  if not callable(getattr(member.scenario, "speed", None)):
    raise ValueError(f"{where}: scenario: {member.scenario!r} has no speed(t)")
  if not isinstance(member.seed, int) or isinstance(member.seed, bool) or member.seed < 0:
    raise ValueError(f"{where}: seed: {member.seed!r}; expected an integer >= 0")
  _number(f"{where}: engage_at_s", member.engage_at_s, 0.0, 1e6)
  if engage_tick(member.engage_at_s) <= ARMED_TICK:
    raise ValueError(f"{where}: engage_at_s: {member.engage_at_s!r}; the stack's start-up (radar silenced, panda "
                     f"armed) takes {ARMED_TICK * DT_CTRL:g} s: press SET after it")
  v0 = member.scenario.speed(0.0)
  if not (isinstance(v0, float | int) and math.isfinite(v0) and v0 >= 0):
    raise ValueError(f"{where}: scenario: initial lead speed {v0!r}; expected a finite speed >= 0")
  n = len(member.followers)
  for key, lo in (("initial_gaps_m", 0.0), ("initial_speeds_mps", -1.0)):
    values = getattr(member, key)
    if values is None:
      continue
    if len(values) != n:
      raise ValueError(f"{where}: {key}: {len(values)} values for {n} followers")
    for i, x in enumerate(values, start=1):
      _number(f"{where}, follower {i}: {key}", x, max(lo, 0.0), 1e5, lo_open=key == "initial_gaps_m")
  cps = []
  for i, cfg in enumerate(member.followers, start=1):
    fw = f"{where}, follower {i}"
    if not isinstance(cfg, VehicleConfig):
      raise ValueError(f"{fw}: expected a VehicleConfig, got {type(cfg).__name__}")
    try:
      sim_switches.check(cfg.switches)
    except ValueError as e:
      raise ValueError(f"{fw}: {e}") from None
    act, radar = cfg.actuator, cfg.radar
    _number(f"{fw}: actuator_strength", act.strength, 0.0, MAX_STRENGTH, lo_open=True)
    _number(f"{fw}: actuator_lag", act.lag_s, 0.0, MAX_LAG_S)
    _number(f"{fw}: actuator_delay", act.delay_s, 0.0, MAX_DELAY_S)
    _number(f"{fw}: radar_noise_dist", radar.noise_dist_m, 0.0, 50.0)
    _number(f"{fw}: radar_noise_speed", radar.noise_speed_mps, 0.0, 20.0)
    _number(f"{fw}: radar_dropout", radar.dropout, 0.0, 1.0)
    key = config_key(cfg)
    try:
      if key not in cache:
        cache[key] = cfg.car_params()
      cps.append(cache[key])
    except (ValueError, KeyError, TypeError) as e:
      text = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
      raise ValueError(f"{fw}: {str(text).strip().splitlines()[0]}") from None
  return cps


# The fields that choose code paths: vehicles are grouped by them (one set of step objects per group)
GROUP_FIELDS = ("planner", "controller", "stoppingControl", "plannerParams.linearVariant", "plannerParams.mpcGrid",
                "plannerParams.mpcIterations", "radarTimeStep")


def group_key(CP) -> tuple:
  return tuple(str(get_field(CP, f)) for f in GROUP_FIELDS)


class StackedParams:
  """The CarParams of many vehicles, read like one CarParams (see the module doc)."""

  def __init__(self, cps: list, path: str = "", _unique=None):
    if _unique is None:   # read each distinct CarParams object once
      ids = {id(cp): i for i, cp in enumerate(dict.fromkeys(cps, None))}
      _unique = (list({id(cp): cp for cp in cps}.values()), np.array([ids[id(cp)] for cp in cps], int))
    self._cps, self._path, self._unique = cps, path, _unique

  def __len__(self) -> int:
    return len(self._cps)

  def __getattr__(self, name: str):
    if name.startswith("_"):
      raise AttributeError(name)
    path = f"{self._path}.{name}" if self._path else name
    unique, inverse = self._unique
    values = [get_field(cp, path) for cp in unique]
    first = values[0]
    if hasattr(first, "schema"):    # a struct: read on
      return StackedParams(self._cps, path, self._unique)
    if isinstance(first, (bool, str)) or not isinstance(first, (int, float)) and not hasattr(first, "__len__"):
      if any(v != first for v in values):
        raise ValueError(f"CarParams {path} differs between vehicles of one group")
      return first
    if isinstance(first, (int, float)):
      arr = np.array(values, dtype=float)
      return float(arr[0]) if np.all(arr == arr[0]) else arr[inverse]
    rows = [list(map(float, v)) for v in values]
    if all(r == rows[0] for r in rows):
      return rows[0]
    width = max(len(r) for r in rows)
    bp_like = path.endswith("BP")
    # pad so that the padding changes nothing: breakpoints beyond the last, the last value repeated
    return np.array([r + [r[-1] + (j + 1 if bp_like else 0.0) for j in range(width - len(r))] for r in rows])[inverse]


@dataclass
class Layout:
  """Where each vehicle of a chunk sits: platoon b's followers are consecutive, nearest the lead first."""
  members: list[PlatoonMember]
  cps: list[list]
  platoon: np.ndarray = field(init=False)      # (N,) platoon of each vehicle
  position: np.ndarray = field(init=False)     # (N,) 1-based follower number in its platoon
  ahead: np.ndarray = field(init=False)        # (N,) index into [cars..., leads...] of the vehicle ahead

  def __post_init__(self):
    sizes = [len(m.followers) for m in self.members]
    n = sum(sizes)
    self.platoon = np.repeat(np.arange(len(sizes)), sizes)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
    self.position = np.arange(n) - starts[self.platoon] + 1
    self.ahead = np.where(self.position == 1, n + self.platoon, np.arange(n) - 1)

  @property
  def n(self) -> int:
    return len(self.platoon)

  @property
  def configs(self) -> list[VehicleConfig]:
    return [cfg for m in self.members for cfg in m.followers]

  @property
  def car_params(self) -> list:
    return [cp for cps in self.cps for cp in cps]

  def actuator_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cfgs = self.configs
    return (np.array([c.actuator.strength for c in cfgs], float), np.array([c.actuator.lag_s for c in cfgs], float),
            np.array([delay_ticks(c.actuator.delay_s) for c in cfgs], int))
