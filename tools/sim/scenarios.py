"""Lead-vehicle speed profiles: the paper's oscillation, step, sine, stop-and-go, a recorded CSV.

Every scenario is a function of time v_lead(t) (m/s); the lead follows it exactly (it is the
platoon's boundary condition). Every parameter is a dataclass field with its unit, range and
meaning (`PARAM_SPECS`), settable from the command line with `--scenario-param NAME=VALUE` and
checked by `make_scenario` (one clear error naming the parameter, the value and the range).
`phases` are the disturbance's acceleration/deceleration phases (direction and begin time) that the
string-stability indices are computed for; `disturbance_end` is when the lead reaches its final
constant speed (infinite for the sine).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

MAX_DURATION_S = 3600.0        # the longest run (and the longest recorded lead) the simulator accepts
MAX_SPEED_MPS = 70.0           # plausible road speeds: 0..70 m/s (252 km/h)
MAX_START_S = 600.0            # begin / hold times


@dataclass(frozen=True)
class Phase:
  name: str          # "acceleration" | "deceleration"
  direction: int     # +1 speeding up, -1 slowing down
  t_begin_s: float


def _phase(direction: float, t: float) -> Phase:
  return Phase("acceleration" if direction > 0 else "deceleration", 1 if direction > 0 else -1, float(t))


def param(unit: str, lo: float, hi: float, doc: str, lo_open: bool = False):
  """Field metadata: the parameter's unit, its allowed range [lo, hi] ((lo, hi] when lo_open) and meaning."""
  return {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "doc": doc}


def speed_param(doc: str):
  return param("m/s", 0.0, MAX_SPEED_MPS, doc)


def time_param(doc: str):
  return param("s", 0.0, MAX_START_S, doc)


def rate_param(doc: str, hi: float = 10.0):
  return param("m/s^2", 0.0, hi, doc, lo_open=True)


@dataclass
class Oscillation:
  """The paper's experiment: cruise at v_low, ramp to v_high, hold, ramp back, hold.
  Defaults: 25 -> 30 -> 25 m/s at +-0.5 m/s^2, starting at t = 20 s, held 15 s at the top. The
  ramps stay inside the followers' comfort limits (A_CRUISE_MAX is ~0.6 m/s^2 at 25 m/s), so what
  propagates is the lead's speed change, not the followers' acceleration cap."""
  v_low: float = field(default=25.0, metadata=speed_param("cruise speed before and after"))
  v_high: float = field(default=30.0, metadata=speed_param("top speed (> v_low)"))
  t_start: float = field(default=20.0, metadata=time_param("the ramp up begins"))
  accel: float = field(default=0.5, metadata=rate_param("ramp up"))
  decel: float = field(default=0.5, metadata=rate_param("ramp down (magnitude)"))
  hold_s: float = field(default=15.0, metadata=time_param("time at v_high"))

  def check(self) -> None:
    if self.v_high <= self.v_low:
      raise ValueError(f"oscillation: v_high ({self.v_high:g}) must be above v_low ({self.v_low:g})")

  @property
  def breakpoints(self) -> tuple[list[float], list[float]]:
    t1 = self.t_start + (self.v_high - self.v_low) / self.accel
    t2 = t1 + self.hold_s
    t3 = t2 + (self.v_high - self.v_low) / self.decel
    return [0.0, self.t_start, t1, t2, t3], [self.v_low, self.v_low, self.v_high, self.v_high, self.v_low]

  def speed(self, t: float) -> float:
    return float(np.interp(t, *self.breakpoints))

  @property
  def phases(self) -> list[Phase]:
    ts = self.breakpoints[0]
    return [_phase(+1, ts[1]), _phase(-1, ts[3])]

  @property
  def disturbance_end(self) -> float:
    return self.breakpoints[0][-1]


@dataclass
class Step:
  """Defaults: 25 m/s, a step (at 2 m/s^2) to 20 m/s at t = 20 s."""
  v0: float = field(default=25.0, metadata=speed_param("speed before the step"))
  v1: float = field(default=20.0, metadata=speed_param("speed after the step (!= v0)"))
  t_step: float = field(default=20.0, metadata=time_param("the step begins"))
  rate: float = field(default=2.0, metadata=rate_param("how fast the speed changes"))

  def check(self) -> None:
    if self.v1 == self.v0:
      raise ValueError(f"step: v1 must differ from v0 (both {self.v0:g})")

  def speed(self, t: float) -> float:
    t_ramp = abs(self.v1 - self.v0) / self.rate
    return float(np.interp(t, [0.0, self.t_step, self.t_step + t_ramp], [self.v0, self.v0, self.v1]))

  @property
  def phases(self) -> list[Phase]:
    return [_phase(self.v1 - self.v0, self.t_step)]

  @property
  def disturbance_end(self) -> float:
    return self.t_step + abs(self.v1 - self.v0) / self.rate


@dataclass
class Sine:
  """Defaults: 25 m/s +- 2 m/s at 0.05 Hz, starting at t = 20 s. It never ends: a run lasts
  `default_duration_s` unless --duration is given."""
  v0: float = field(default=25.0, metadata=speed_param("mean speed"))
  amplitude: float = field(default=2.0, metadata=param("m/s", 0.0, 35.0, "speed amplitude (v0 +- it stays in "
                                                                                "0..70 m/s)", lo_open=True))
  frequency_hz: float = field(default=0.05, metadata=param("Hz", 0.0, 1.0, "oscillation frequency", lo_open=True))
  t_start: float = field(default=20.0, metadata=time_param("the oscillation begins"))
  default_duration_s = 120.0

  def check(self) -> None:
    if self.v0 - self.amplitude < 0 or self.v0 + self.amplitude > MAX_SPEED_MPS:
      raise ValueError(f"sine: v0 +- amplitude ({self.v0:g} +- {self.amplitude:g}) must stay within "
                       f"0..{MAX_SPEED_MPS:g} m/s")

  def speed(self, t: float) -> float:
    if t < self.t_start:
      return self.v0
    return self.v0 + self.amplitude * math.sin(2 * math.pi * self.frequency_hz * (t - self.t_start))

  @property
  def phases(self) -> list[Phase]:
    """Half periods between the extremes, the first from v0 up to the first crest."""
    period = 1.0 / self.frequency_hz
    out, t, direction = [], self.t_start, 1
    while t < MAX_DURATION_S:
      out.append(_phase(direction, t))
      t = self.t_start + period / 4 if len(out) == 1 else t + period / 2
      direction = -direction
    return out

  @property
  def disturbance_end(self) -> float:
    return math.inf


@dataclass
class StopAndGo:
  """Defaults: 15 m/s, brake at 1.5 m/s^2 to a stop at t = 20 s, stand 5 s, pull away at 1 m/s^2."""
  v0: float = field(default=15.0, metadata=param("m/s", 0.0, MAX_SPEED_MPS, "speed before and after",
                                                 lo_open=True))
  t_start: float = field(default=20.0, metadata=time_param("braking begins"))
  decel: float = field(default=1.5, metadata=rate_param("braking (magnitude)"))
  stand_s: float = field(default=5.0, metadata=time_param("time stopped"))
  accel: float = field(default=1.0, metadata=rate_param("pulling away"))

  def check(self) -> None:
    pass

  @property
  def breakpoints(self) -> tuple[list[float], list[float]]:
    t1 = self.t_start + self.v0 / self.decel
    t2 = t1 + self.stand_s
    t3 = t2 + self.v0 / self.accel
    return [0.0, self.t_start, t1, t2, t3], [self.v0, self.v0, 0.0, 0.0, self.v0]

  def speed(self, t: float) -> float:
    return float(np.interp(t, *self.breakpoints))

  @property
  def phases(self) -> list[Phase]:
    ts = self.breakpoints[0]
    return [_phase(-1, ts[1]), _phase(+1, ts[3])]

  @property
  def disturbance_end(self) -> float:
    return self.breakpoints[0][-1]


@dataclass
class RecordedLead:
  """A recorded lead speed: a CSV with a time and a speed column (OpenACC: `Time`, `Speed1`; rows
  before the header are skipped, empty cells too). Times must be finite and strictly increasing,
  speeds finite and within 0..70 m/s. After the recording the lead holds its last speed."""
  t: np.ndarray
  v: np.ndarray
  source: str = ""
  phases: list = field(default_factory=list)   # a recording has no defined phases: no per-phase indices

  def speed(self, t: float) -> float:
    return float(np.interp(t, self.t, self.v))

  @property
  def disturbance_end(self) -> float:
    return float(self.t[-1])

  @classmethod
  def from_csv(cls, path: str | Path, time_col: str = "Time", speed_col: str = "Speed1") -> RecordedLead:
    path = Path(path)
    if path.is_dir():
      raise ValueError(f"--lead-csv {path}: is a directory; expected a CSV file")
    try:
      with open(path, newline="") as f:
        rows = list(csv.reader(f))
    except UnicodeDecodeError:
      raise ValueError(f"--lead-csv {path}: not a text CSV file") from None
    except OSError as e:
      raise ValueError(f"--lead-csv {path}: {e.strerror or e}") from None
    header_idx = next((i for i, r in enumerate(rows) if time_col in r and speed_col in r), None)
    if header_idx is None:
      raise ValueError(f"{path}: no header row with columns {time_col!r} and {speed_col!r} "
                       "(expected the OpenACC format: Time, Speed1, ...)")
    header = rows[header_idx]
    ti, vi = header.index(time_col), header.index(speed_col)
    ts, vs = [], []
    for n, r in enumerate(rows[header_idx + 1:], start=header_idx + 2):
      if len(r) <= max(ti, vi) or not r[ti].strip() or not r[vi].strip():
        continue  # OpenACC leaves some cells empty
      try:
        tn, vn = float(r[ti]), float(r[vi])
      except ValueError:
        raise ValueError(f"{path}:{n}: not a number in {time_col}/{speed_col}: {r[ti]!r}, {r[vi]!r}") from None
      if not math.isfinite(tn):
        raise ValueError(f"{path}:{n}: {time_col} {r[ti]!r} is not a finite number")
      if not math.isfinite(vn) or not 0.0 <= vn <= MAX_SPEED_MPS:
        raise ValueError(f"{path}:{n}: {speed_col} {r[vi]!r} is not a plausible speed "
                         f"(expected 0..{MAX_SPEED_MPS:g} m/s; negative, non-finite or larger values are refused)")
      if ts and tn <= ts[-1]:
        raise ValueError(f"{path}:{n}: {time_col} {r[ti]!r} is not strictly increasing (previous {ts[-1]:g})")
      ts.append(tn)
      vs.append(vn)
    if len(ts) < 2:
      raise ValueError(f"{path}: fewer than two rows with both {time_col} and {speed_col}")
    if ts[-1] - ts[0] > MAX_DURATION_S:
      raise ValueError(f"{path}: the recording spans {ts[-1] - ts[0]:g} s; at most {MAX_DURATION_S:g} s is simulated")
    return cls(np.asarray(ts) - ts[0], np.asarray(vs), str(path))


SCENARIOS = {"oscillation": Oscillation, "step": Step, "sine": Sine, "stop-and-go": StopAndGo}
CSV_PARAMS = {"time_col": "the CSV's time column (s)", "speed_col": "the CSV's lead-speed column (m/s)"}


def param_specs(name: str) -> dict[str, dict]:
  """NAME -> metadata (unit, lo, hi, lo_open, doc, default) of a scenario's parameters."""
  if name == "csv":
    return {k: {"unit": "text", "doc": doc, "default": d} for (k, doc), d in zip(CSV_PARAMS.items(),
                                                                                 ("Time", "Speed1"))}
  return {f.name: {**f.metadata, "default": f.default} for f in fields(SCENARIOS[name])}


def params_help() -> str:
  """The --scenario-param list for --help and the README."""
  lines = []
  for name in [*SCENARIOS, "csv"]:
    items = []
    for k, m in param_specs(name).items():
      if m["unit"] == "text":
        items.append(f"{k} (default {m['default']}: {m['doc']})")
      else:
        lo = f"{'(' if m['lo_open'] else '['}{m['lo']:g}"
        items.append(f"{k}={m['default']:g} {m['unit']} {lo}..{m['hi']:g}]: {m['doc']}")
    lines.append(f"  {name}: " + "; ".join(items))
  return "\n".join(lines)


def parse_scenario_params(name: str, items: list[str]) -> dict:
  """['v_high=32', ...] -> {'v_high': 32.0}: names known for `name`, values numbers (text for csv)."""
  if name != "csv" and name not in SCENARIOS:
    raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join([*SCENARIOS, 'csv'])}")
  specs = param_specs(name)
  out = {}
  for item in items:
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
      raise ValueError(f"--scenario-param {item!r}: expected NAME=VALUE")
    if key not in specs:
      raise ValueError(f"--scenario-param {key}: not a parameter of scenario {name!r}; "
                       f"its parameters: {', '.join(specs)}")
    if specs[key]["unit"] == "text":
      out[key] = raw
      continue
    try:
      out[key] = float(raw)
    except ValueError:
      raise ValueError(f"--scenario-param {key}={raw!r}: expected a number in {specs[key]['unit']}") from None
  return out


def _check_range(name: str, key: str, value, spec: dict) -> None:
  if isinstance(value, bool) or not isinstance(value, (int, float)):
    raise ValueError(f"scenario {name}: {key}={value!r} must be a number ({spec['unit']})")
  lo, hi = spec["lo"], spec["hi"]
  ok = math.isfinite(value) and (value > lo if spec["lo_open"] else value >= lo) and value <= hi
  if not ok:
    bracket = "(" if spec["lo_open"] else "["
    raise ValueError(f"scenario {name}: {key}={value:g} is out of range; expected {bracket}{lo:g}, {hi:g}] "
                     f"{spec['unit']} ({spec['doc']})")


def make_scenario(name: str, lead_csv: str | None = None, **params):
  """The scenario `name` with `params` (typed values), every one range-checked."""
  if name == "csv":
    if not lead_csv:
      raise ValueError("--scenario csv needs --lead-csv PATH (OpenACC format)")
    unknown = set(params) - set(CSV_PARAMS)
    if unknown:
      raise ValueError(f"scenario csv: unknown parameters {sorted(unknown)}; its parameters: {', '.join(CSV_PARAMS)}")
    return RecordedLead.from_csv(lead_csv, **params)
  if name not in SCENARIOS:
    raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join([*SCENARIOS, 'csv'])}")
  specs = param_specs(name)
  for key, value in params.items():
    if key not in specs:
      raise ValueError(f"scenario {name}: unknown parameter {key!r}; its parameters: {', '.join(specs)}")
    _check_range(name, key, value, specs[key])
  scenario = SCENARIOS[name](**{k: float(v) for k, v in params.items()})
  scenario.check()
  return scenario
