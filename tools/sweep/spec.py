"""What a sweep is: fixed settings, swept fields (grids, seeded random samples), and how one config becomes a
batch-engine PlatoonMember.

A sweep definition (a YAML or JSON file, or built from `longpilot sweep` options) is a mapping:

    scenario: oscillation            # any `longpilot sim --scenario` except csv
    followers: 5
    duration_s: 100                  # default: the lead's disturbance end + 60 s (the sine: its 120 s)
    seed: 0                          # radar noise and the random samples
    metrics: full                    # full: every metrics.json field (from traces); stream: the engine's own
    fixed: {planner: linear, preset: default, plannerParams.linearVariant: paper}
    grid:  {computeGbScale: [2, 3, 4], kp_scale: [1, 2]}
    random: {actuator_lag_s: [0.0, 0.5]}     # [lo, hi], uniform
    samples: 10                               # random samples per grid point (the same N for every point)

A NAME (in fixed, grid or random) is one of
  planner, preset                                    the stack (`longpilot sim --planner/--preset`)
  actuator_strength, actuator_lag_s, actuator_delay_s  the simulated car's actuator
  seed                                               the member's radar-noise seed
  kp_scale, ki_scale, kf_scale, gain_scale           factors on the preset's k_p(v), k_i(v), k_f tables (gain_scale:
                                                     all three, the paper's §5 scale s)
  linear_k                                           the linear planner's k (1/s), constant over speed
  a scenario parameter                               `longpilot sim --scenario-param` names (tools/sim/scenarios.py)
  any CarParams field by dotted path                 `longpilot sim --param` names, e.g. longitudinalTuning.kf
Configs are the product of the grids (in the order given, the last varying fastest) times the random samples;
config_id numbers them from 0 in that order, so a definition always yields the same configs.

Every definition is checked before anything runs: a bad one is a ValueError whose one line names the file or
option, the field and the value, and says what is expected.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from selfdrive.car.honda.values import PRESETS
from tools.sim.scenarios import MAX_DURATION_S, SCENARIOS, make_scenario, param_specs

PLANNERS = ("linear", "mpc", "idm")
ACTUATOR_FIELDS = {"actuator_strength": (0.0, 10.0, True), "actuator_lag_s": (0.0, 10.0, False),
                   "actuator_delay_s": (0.0, 5.0, False)}
SCALE_FIELDS = ("kp_scale", "ki_scale", "kf_scale", "gain_scale")
DERIVED_FIELDS = (*SCALE_FIELDS, "linear_k")
TOP_KEYS = {"scenario", "followers", "duration_s", "seed", "metrics", "fixed", "grid", "random", "samples",
            "chunk_configs"}
METRIC_MODES = ("full", "stream")
SETTLE_AFTER_S = 60.0      # default duration: this long after the lead's disturbance ends
MAX_CONFIGS = 10_000_000
MAX_FOLLOWERS = 100
# Chunks (default): at least MIN_CHUNKS of them so a few workers share the work, each at most this many vehicles:
# the batch engine's cost is mostly per tick (~150 NumPy calls), so big chunks are cheap per vehicle; `full`
# metrics keep every trace of a chunk in memory (~1.4 MB per vehicle and 100 s).
CHUNK_VEHICLES = {"stream": 2048, "full": 128}
MIN_CHUNKS = 8


@dataclass
class Sweep:
  """A checked sweep definition (see the module doc)."""
  scenario: str = "oscillation"
  followers: int = 5
  duration_s: float | None = None
  seed: int = 0
  metrics: str = "full"
  fixed: dict = field(default_factory=dict)
  grid: dict = field(default_factory=dict)
  random: dict = field(default_factory=dict)
  samples: int = 0
  chunk_configs: int | None = None     # None: the default (CHUNK_VEHICLES, MIN_CHUNKS)

  @property
  def swept(self) -> list[str]:
    return [*self.grid, *self.random]

  def definition(self) -> dict:
    return {"scenario": self.scenario, "followers": self.followers, "duration_s": self.duration(),
            "seed": self.seed, "metrics": self.metrics, "fixed": self.fixed, "grid": self.grid,
            "random": {k: list(v) for k, v in self.random.items()}, "samples": self.samples,
            "chunk_configs": self.chunk_size()}

  def n_configs(self) -> int:
    return math.prod(len(v) for v in self.grid.values()) * max(self.samples, 1)

  def chunk_size(self) -> int:
    """Configs per chunk: given, or the default (a function of the definition only, never of the executor)."""
    if self.chunk_configs is not None:
      return self.chunk_configs
    cap = max(CHUNK_VEHICLES[self.metrics] // self.followers, 1)
    return max(1, min(cap, math.ceil(self.n_configs() / MIN_CHUNKS)))

  def digest(self) -> str:
    """Identifies the configs and how they are chunked: --resume refuses an OUT of another definition."""
    return hashlib.sha256(json.dumps(self.definition(), sort_keys=True).encode()).hexdigest()[:16]

  def configs(self) -> list[dict]:
    """Every config: {NAME: value} of the swept fields, config_id = list index."""
    grid = list(itertools.product(*self.grid.values())) if self.grid else [()]
    draws = self.random_draws()
    out = []
    for point in grid:
      g = dict(zip(self.grid, point))
      out += [{**g, **d} for d in draws] if draws else [g]
    return out

  def random_draws(self) -> list[dict]:
    if not self.random:
      return []
    rng = np.random.default_rng(self.seed)
    cols = {k: rng.uniform(lo, hi, self.samples) for k, (lo, hi) in self.random.items()}
    return [{k: float(cols[k][n]) for k in self.random} for n in range(self.samples)]

  def scenario_of(self, values: dict):
    names = param_specs(self.scenario)
    params = {k: v for k, v in {**self.fixed, **values}.items() if k in names}
    return make_scenario(self.scenario, **params)

  def duration(self) -> float:
    """One duration for every config (the longest any needs), so a config's result never depends on which
    others share its chunk."""
    if self.duration_s is not None:
      return float(self.duration_s)
    sc = SCENARIOS[self.scenario]
    if math.isinf(self.scenario_of({}).disturbance_end):
      return float(sc.default_duration_s)
    ends = [self.scenario_of(v).disturbance_end for v in self.scenario_extremes()]
    return float(min(max(ends) + SETTLE_AFTER_S, MAX_DURATION_S))

  def scenario_extremes(self) -> list[dict]:
    """The swept scenario values at their grid/random extremes (the disturbance ends latest at one of them:
    every scenario's end is monotonic in each parameter)."""
    names = param_specs(self.scenario)
    choices = [[min(v), max(v)] for k, v in self.grid.items() if k in names]
    keys = [k for k in self.grid if k in names]
    choices += [list(v) for k, v in self.random.items() if k in names]
    keys += [k for k in self.random if k in names]
    return [dict(zip(keys, c)) for c in itertools.product(*choices)] if keys else [{}]


def kind_of(name: str, scenario: str) -> str:
  """planner, preset, actuator, seed, derived, scenario or carparams."""
  if name in ("planner", "preset", "seed"):
    return name
  if name in ACTUATOR_FIELDS:
    return "actuator"
  if name in DERIVED_FIELDS:
    return "derived"
  if name in param_specs(scenario):
    return "scenario"
  return "carparams"


def check_value(where: str, name: str, value, scenario: str):
  """The value for field `name`, or ValueError naming `where`, the field and what is expected."""
  kind = kind_of(name, scenario)
  if kind == "planner" and value not in PLANNERS:
    raise ValueError(f"{where}: planner: {value!r}; choose one of {', '.join(PLANNERS)}")
  if kind == "preset" and value not in PRESETS:
    raise ValueError(f"{where}: preset: {value!r}; choose one of {', '.join(PRESETS)}")
  if kind == "seed" and (isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**32):
    raise ValueError(f"{where}: seed: {value!r}; expected an integer in [0, 2^32)")
  if kind in ("actuator", "derived", "scenario"):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
      raise ValueError(f"{where}: {name}: {value!r}; expected a finite number")
    if kind == "actuator":
      lo, hi, lo_open = ACTUATOR_FIELDS[name]
      if not ((value > lo if lo_open else value >= lo) and value <= hi):
        raise ValueError(f"{where}: {name}: {value!r}; expected a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    if kind == "derived" and value <= 0:
      raise ValueError(f"{where}: {name}: {value!r}; expected a number > 0")
    value = float(value)
  return value


def _parse_text(raw: str):
  """A command-line value: JSON (numbers, lists, true/false) or bare text (planner names, mpcGrid=op10s)."""
  try:
    return json.loads(raw)
  except json.JSONDecodeError:
    return raw


def parse_grid_option(item: str) -> tuple[str, list]:
  name, sep, raw = item.partition("=")
  if not sep or not name.strip() or not raw.strip():
    raise ValueError(f"--grid {item!r}: expected NAME=v1,v2,... (e.g. computeGbScale=2,3,4)")
  return name.strip(), [_parse_text(v.strip()) for v in raw.split(",")]


def parse_random_option(item: str) -> tuple[str, list]:
  name, sep, raw = item.partition("=")
  lo, colon, hi = raw.partition(":")
  try:
    bounds = [float(lo), float(hi)]
  except ValueError:
    bounds = None
  if not sep or not name.strip() or not colon or bounds is None:
    raise ValueError(f"--random {item!r}: expected NAME=LO:HI with numbers (e.g. actuator_lag_s=0:0.5)")
  return name.strip(), bounds


def load_file(path: Path) -> dict:
  """A sweep file's mapping: YAML (.yaml/.yml) or JSON."""
  path = Path(path)
  if path.is_dir():
    raise ValueError(f"sweep file {path}: is a directory; expected a YAML or JSON file")
  try:
    text = path.read_text()
  except (OSError, UnicodeDecodeError) as e:
    raise ValueError(f"sweep file {path}: {getattr(e, 'strerror', None) or e}") from None
  try:
    if path.suffix.lower() in (".yaml", ".yml"):
      import yaml
      data = yaml.safe_load(text)
    else:
      data = json.loads(text)
  except json.JSONDecodeError as e:
    raise ValueError(f"sweep file {path}: not JSON: {e.msg} at line {e.lineno}") from None
  except Exception as e:   # yaml.YAMLError: its message spans lines
    mark = getattr(e, "problem_mark", None)
    at = f" at line {mark.line + 1}" if mark is not None else ""
    raise ValueError(f"sweep file {path}: not YAML: {getattr(e, 'problem', None) or type(e).__name__}{at}") from None
  if not isinstance(data, dict):
    raise ValueError(f"sweep file {path}: expected a mapping with keys {', '.join(sorted(TOP_KEYS))}")
  return data


def _integer(where: str, value, lo: int, hi: int) -> int:
  if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
    raise ValueError(f"{where}: {value!r}; expected an integer in [{lo}, {hi}]")
  return value


def build(data: dict, where: str = "sweep") -> Sweep:
  """A checked Sweep from a definition mapping (see the module doc); `where` names its source in errors."""
  unknown = set(data) - TOP_KEYS
  if unknown:
    raise ValueError(f"{where}: unknown keys {sorted(unknown)}; allowed {', '.join(sorted(TOP_KEYS))}")
  scenario = data.get("scenario", "oscillation")
  if scenario not in SCENARIOS:
    raise ValueError(f"{where}: scenario: {scenario!r}; choose one of {', '.join(SCENARIOS)}")
  s = Sweep(scenario=scenario)
  s.followers = _integer(f"{where}: followers", data.get("followers", 5), 1, MAX_FOLLOWERS)
  s.seed = _integer(f"{where}: seed", data.get("seed", 0), 0, 2**32 - 1)
  s.samples = _integer(f"{where}: samples", data.get("samples", 0), 0, MAX_CONFIGS)
  if data.get("chunk_configs") is not None:
    s.chunk_configs = _integer(f"{where}: chunk_configs", data["chunk_configs"], 1, 100_000)
  s.metrics = data.get("metrics", "full")
  if s.metrics not in METRIC_MODES:
    raise ValueError(f"{where}: metrics: {s.metrics!r}; choose one of {', '.join(METRIC_MODES)}")
  d = data.get("duration_s")
  if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 < d <= MAX_DURATION_S):
    raise ValueError(f"{where}: duration_s: {d!r}; expected a number of seconds in (0, {MAX_DURATION_S:g}]")
  s.duration_s = None if d is None else float(d)
  for key in ("fixed", "grid", "random"):
    if not isinstance(data.get(key, {}), dict):
      raise ValueError(f"{where}: {key}: expected a mapping of NAME to {'a value' if key == 'fixed' else 'values'}")
  s.fixed = {k: check_value(f"{where}: fixed", k, v, scenario) for k, v in data.get("fixed", {}).items()}
  for name, values in data.get("grid", {}).items():
    if not isinstance(values, list) or not values:
      raise ValueError(f"{where}: grid: {name}: expected a non-empty list of values")
    s.grid[name] = [check_value(f"{where}: grid", name, v, scenario) for v in values]
    if len({json.dumps(v) for v in s.grid[name]}) != len(values):
      raise ValueError(f"{where}: grid: {name}: {values!r} repeats a value")
  for name, bounds in data.get("random", {}).items():
    ok = isinstance(bounds, list) and len(bounds) == 2 and all(
      isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bounds)
    if not ok or bounds[0] >= bounds[1]:
      raise ValueError(f"{where}: random: {name}: {bounds!r}; expected [lo, hi] with finite numbers lo < hi")
    if kind_of(name, scenario) not in ("actuator", "derived", "scenario", "carparams"):
      raise ValueError(f"{where}: random: {name}: not a numeric field; sweep it with grid")
    for b in bounds:
      check_value(f"{where}: random", name, b, scenario)
    s.random[name] = [float(b) for b in bounds]
  both = (set(s.grid) & set(s.random)) | (set(s.fixed) & set(s.swept))
  if both:
    raise ValueError(f"{where}: {sorted(both)} given more than once (fixed, grid, random)")
  if s.random and not s.samples:
    raise ValueError(f"{where}: random fields {sorted(s.random)} need samples >= 1 (--samples N)")
  if s.samples and not s.random:
    raise ValueError(f"{where}: samples: {s.samples} but no random fields (--random NAME=LO:HI)")
  if not s.swept:
    raise ValueError(f"{where}: nothing to sweep: give grid or random fields (--grid NAME=v1,v2 / --random)")
  n = s.n_configs()
  if n > MAX_CONFIGS:
    raise ValueError(f"{where}: {n} configs; at most {MAX_CONFIGS}")
  _check_configs(s, where)
  s.duration()   # the scenario at the swept extremes must build
  return s


def _check_configs(s: Sweep, where: str) -> None:
  """Build the scenario and the CarParams of every distinct non-scenario setting once: a bad CarParams field or
  value, or a scenario parameter out of range, is one line before anything runs."""
  from tools.sim.batch.members import PlatoonMember, check_member
  try:
    for values in s.scenario_extremes():
      s.scenario_of(values)
  except ValueError as e:
    raise ValueError(f"{where}: {e}") from None
  names = param_specs(s.scenario)
  seen = set()
  cache: dict = {}
  for values in itertools.product(*[[(k, v) for v in vs] for k, vs in s.grid.items() if k not in names]):
    for draw in ([{k: lo for k, (lo, _) in s.random.items()}, {k: hi for k, (_, hi) in s.random.items()}]
                 if s.random else [{}]):
      cfg = {**dict(values), **{k: v for k, v in draw.items() if k not in names}}
      key = json.dumps(cfg, sort_keys=True)
      if key in seen:
        continue
      seen.add(key)
      try:
        check_member(1, PlatoonMember(s.scenario_of({}), vehicle_configs(s, cfg)[:1], seed=0), cache)
      except (ValueError, KeyError, TypeError) as e:
        text = str(e).removeprefix("member 1, follower 1: ").removeprefix("member 1: ")
        raise ValueError(f"{where}: {_config_text(cfg)}: {text}") from None


def _config_text(values: dict) -> str:
  return ", ".join(f"{k}={v}" for k, v in values.items()) or "the fixed settings"


def vehicle_configs(s: Sweep, values: dict) -> list:
  """The followers of one config: every follower the same (fixed settings, then the config's values)."""
  from selfdrive.car.interfaces import get_field
  from tools.sim.lockstep import VehicleConfig
  from tools.sim.simulated_civic import ActuatorModel
  merged = {**s.fixed, **values}
  names = param_specs(s.scenario)
  planner, preset = merged.get("planner", "linear"), merged.get("preset", "default")
  overrides = {k: v for k, v in merged.items() if kind_of(k, s.scenario) == "carparams" and k not in names}
  scales = {k: merged[k] for k in SCALE_FIELDS if k in merged}
  if scales:
    base = VehicleConfig(planner, preset, overrides).car_params()
    g = scales.get("gain_scale", 1.0)
    for key, scale_name in (("kpV", "kp_scale"), ("kiV", "ki_scale")):
      factor = g * scales.get(scale_name, 1.0)
      overrides[f"longitudinalTuning.{key}"] = [factor * x for x in get_field(base, f"longitudinalTuning.{key}")]
    overrides["longitudinalTuning.kf"] = g * scales.get("kf_scale", 1.0) * base.longitudinalTuning.kf
  if "linear_k" in merged:
    overrides["plannerParams.linearKV"] = [merged["linear_k"]] * 2
  act = ActuatorModel(merged.get("actuator_strength", 1.0), merged.get("actuator_lag_s", 0.0),
                      merged.get("actuator_delay_s", 0.0))
  cfg = VehicleConfig(planner, preset, overrides, act)
  return [cfg] * s.followers


def member(s: Sweep, values: dict):
  from tools.sim.batch import PlatoonMember
  merged = {**s.fixed, **values}
  return PlatoonMember(s.scenario_of(values), vehicle_configs(s, values), seed=int(merged.get("seed", s.seed)))
