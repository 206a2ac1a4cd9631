"""Lead-vehicle speed profiles: the paper's oscillation, step, sine, stop-and-go, a recorded CSV.

Every scenario is a function of time v_lead(t) (m/s) plus its accel a_lead(t); the lead follows it
exactly (it is the platoon's boundary condition). Defaults are documented on each dataclass.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Oscillation:
  """The paper's experiment: cruise at v_low, ramp to v_high, hold, ramp back, hold.
  Defaults: 25 -> 30 -> 25 m/s at +-0.5 m/s^2, starting at t = 20 s, held 15 s at the top. The
  ramps stay inside the followers' comfort limits (A_CRUISE_MAX is ~0.6 m/s^2 at 25 m/s), so what
  propagates is the lead's speed change, not the followers' acceleration cap."""
  v_low: float = 25.0
  v_high: float = 30.0
  t_start: float = 20.0
  accel: float = 0.5           # m/s^2, up
  decel: float = 0.5           # m/s^2, down (magnitude)
  hold_s: float = 15.0
  default_duration_s = 100.0

  @property
  def breakpoints(self) -> tuple[list[float], list[float]]:
    t_up = (self.v_high - self.v_low) / self.accel
    t_dn = (self.v_high - self.v_low) / self.decel
    t1 = self.t_start + t_up
    t2 = t1 + self.hold_s
    t3 = t2 + t_dn
    return [0.0, self.t_start, t1, t2, t3], [self.v_low, self.v_low, self.v_high, self.v_high, self.v_low]

  def speed(self, t: float) -> float:
    return float(np.interp(t, *self.breakpoints))

  @property
  def disturbance_end(self) -> float:
    return self.breakpoints[0][-1]


@dataclass
class Step:
  """Defaults: 25 m/s, a step (at 2 m/s^2) to 20 m/s at t = 20 s."""
  v0: float = 25.0
  v1: float = 20.0
  t_step: float = 20.0
  rate: float = 2.0
  default_duration_s = 80.0

  def speed(self, t: float) -> float:
    t_ramp = abs(self.v1 - self.v0) / self.rate
    return float(np.interp(t, [0.0, self.t_step, self.t_step + t_ramp], [self.v0, self.v0, self.v1]))

  @property
  def disturbance_end(self) -> float:
    return self.t_step + abs(self.v1 - self.v0) / self.rate


@dataclass
class Sine:
  """Defaults: 25 m/s +- 2 m/s at 0.05 Hz, starting at t = 20 s."""
  v0: float = 25.0
  amplitude: float = 2.0
  frequency_hz: float = 0.05
  t_start: float = 20.0
  default_duration_s = 120.0

  def speed(self, t: float) -> float:
    if t < self.t_start:
      return self.v0
    return self.v0 + self.amplitude * math.sin(2 * math.pi * self.frequency_hz * (t - self.t_start))

  @property
  def disturbance_end(self) -> float:
    return math.inf


@dataclass
class StopAndGo:
  """Defaults: 15 m/s, brake at 1.5 m/s^2 to a stop at t = 20 s, stand 5 s, pull away at 1 m/s^2."""
  v0: float = 15.0
  t_start: float = 20.0
  decel: float = 1.5
  stand_s: float = 5.0
  accel: float = 1.0
  default_duration_s = 80.0

  def speed(self, t: float) -> float:
    t1 = self.t_start + self.v0 / self.decel
    t2 = t1 + self.stand_s
    t3 = t2 + self.v0 / self.accel
    return float(np.interp(t, [0.0, self.t_start, t1, t2, t3], [self.v0, self.v0, 0.0, 0.0, self.v0]))

  @property
  def disturbance_end(self) -> float:
    return self.t_start + self.v0 / self.decel + self.stand_s + self.v0 / self.accel


@dataclass
class RecordedLead:
  """A recorded lead speed: OpenACC CSV (`Time`, `Speed1`; header rows before it are skipped)."""
  t: np.ndarray
  v: np.ndarray
  source: str = ""

  def speed(self, t: float) -> float:
    return float(np.interp(t, self.t, self.v))

  @property
  def disturbance_end(self) -> float:
    return float(self.t[-1])

  @property
  def default_duration_s(self) -> float:
    return float(self.t[-1])

  @classmethod
  def from_csv(cls, path: str | Path, time_col: str = "Time", speed_col: str = "Speed1") -> RecordedLead:
    path = Path(path)
    with open(path, newline="") as f:
      rows = list(csv.reader(f))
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
        ts.append(float(r[ti]))
        vs.append(float(r[vi]))
      except ValueError:
        raise ValueError(f"{path}:{n}: not a number in {time_col}/{speed_col}: {r[ti]!r}, {r[vi]!r}") from None
    if len(ts) < 2:
      raise ValueError(f"{path}: fewer than two rows with both {time_col} and {speed_col}")
    t = np.asarray(ts) - ts[0]
    if np.any(np.diff(t) <= 0):
      raise ValueError(f"{path}: {time_col} is not strictly increasing")
    v = np.asarray(vs)
    if np.any(v < 0) or not np.all(np.isfinite(v)):
      raise ValueError(f"{path}: {speed_col} has negative or non-finite speeds")
    return cls(t, v, str(path))


SCENARIOS = {"oscillation": Oscillation, "step": Step, "sine": Sine, "stop-and-go": StopAndGo}


def make_scenario(name: str, lead_csv: str | None = None, **params):
  if name == "csv":
    if not lead_csv:
      raise ValueError("--scenario csv needs --lead-csv PATH (OpenACC format)")
    return RecordedLead.from_csv(lead_csv)
  if name not in SCENARIOS:
    raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join([*SCENARIOS, 'csv'])}")
  return SCENARIOS[name](**params)
