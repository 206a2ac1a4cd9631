"""The paper's §5 tuning procedure, automated on the batch engine.

1. Initial gains from the car's acceleration bound a*(v) = A (1 - v / V) + B (the paper's example: A = 1.0 m/s^2,
   V = 40 m/s, B = 0.5 m/s^2): k_p(v) = a*(v) / 2, k_i(v) = k_p(v) / 10, both as two-point tables over [0, V] m/s
   (exact there: a* is linear in v; flat beyond, as every gain table), k_f from the preset (PIF, the MPC).
2. A scale s >= 1 on k_p, k_i and k_f together (the initial gains are feasible but string unstable: the paper
   raises them), every candidate s of the search range simulated at once on the batch engine, on two tests:
   the paper's oscillation (25 -> 30 -> 25 m/s) and a sine of the lead's speed.
3. The tuned s is the smallest candidate with, on both tests, every follower's amplification <= 1 and no
   collision, and on the oscillation every follower's steady-state oscillation amplitude (half the
   peak-to-peak speed over the run's last 20 s, metrics.json's steady_oscillation_mps / 2) below 0.05 m/s.
   If no candidate meets every criterion, the result says so and names the best (smallest worst-case
   amplification among those without collision); the criteria are never relaxed.

The metrics are metrics.json's, computed from each member's traces by tools.analysis.string_stability
(platoon_metrics, the one implementation `longpilot sim` uses): the batch engine streams amplification and
collision but not the steady-state oscillation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tools.sim.cli import SETTLE_TIMEOUT_S

MAX_AMPLIFICATION = 1.0
MAX_STEADY_AMPLITUDE_MPS = 0.05
DEFAULT_SCALES = tuple(round(1.0 + 0.25 * n, 2) for n in range(29))    # 1.0 .. 8.0
# The oscillation test runs as long as `longpilot sim` lets a run settle (its until-settled cap): the steady-state
# criterion reads the run's last 20 s, which 60 s after the disturbance is still the transient for an MPC
# platoon (settling times up to 110 s measured on 5 followers)
SETTLE_AFTER_S = SETTLE_TIMEOUT_S


@dataclass(frozen=True)
class AStar:
  """a*(v) = a (1 - v / v_max) + b, m/s^2: the acceleration the car can reach at speed v."""
  a: float = 1.0
  v_max: float = 40.0
  b: float = 0.5

  def at(self, v: float) -> float:
    return self.a * (1.0 - v / self.v_max) + self.b


@dataclass
class TuneSetup:
  planner: str = "linear"
  preset: str = "default"
  followers: int = 5
  a_star: AStar = field(default_factory=AStar)
  scales: tuple[float, ...] = DEFAULT_SCALES
  actuator_strength: float = 1.0
  actuator_lag_s: float = 0.0
  actuator_delay_s: float = 0.0
  sine_amplitude_mps: float = 1.0
  sine_frequency_hz: float = 0.05
  sine_duration_s: float = 120.0
  params: dict = field(default_factory=dict)    # further CarParams overrides (e.g. computeGbScale)

  def gains(self, s: float) -> dict:
    """CarParams overrides of scale s: k_p = s a*/2, k_i = k_p/10 over [0, V], k_f = s k_f(preset) for the MPC."""
    from tools.sim.lockstep import VehicleConfig
    bp = [0.0, self.a_star.v_max]
    kp = [s * self.a_star.at(v) / 2.0 for v in bp]
    out = {"longitudinalTuning.kpBP": bp, "longitudinalTuning.kpV": kp,
           "longitudinalTuning.kiBP": bp, "longitudinalTuning.kiV": [k / 10.0 for k in kp]}
    if self.planner != "linear":    # PIF: the MPC's and IDM's a_target feeds forward
      kf = VehicleConfig(self.planner, self.preset, self.params).car_params().longitudinalTuning.kf
      out["longitudinalTuning.kf"] = s * kf
    return out

  def configs(self, s: float) -> list:
    from tools.sim.lockstep import VehicleConfig
    from tools.sim.simulated_civic import ActuatorModel
    act = ActuatorModel(self.actuator_strength, self.actuator_lag_s, self.actuator_delay_s)
    return [VehicleConfig(self.planner, self.preset, {**self.params, **self.gains(s)}, act)] * self.followers

  def tests(self) -> dict:
    """test name -> (scenario, duration_s)."""
    from tools.sim.scenarios import make_scenario
    osc = make_scenario("oscillation")
    sine = make_scenario("sine", amplitude=self.sine_amplitude_mps, frequency_hz=self.sine_frequency_hz)
    return {"oscillation": (osc, osc.disturbance_end + SETTLE_AFTER_S), "sine": (sine, self.sine_duration_s)}


def evaluate(setup: TuneSetup, workers: int | None = None) -> list[dict]:
  """One record per candidate s: per test the followers' amplification, steady amplitude, collision, and
  whether s meets every criterion."""
  from tools.analysis.string_stability import platoon_metrics
  from tools.sim.batch import PlatoonMember, simulate
  per_test = {}
  for name, (scenario, duration) in setup.tests().items():
    members = [PlatoonMember(scenario, setup.configs(s)) for s in setup.scales]
    res = simulate(members, duration, traces=True, workers=workers, chunk_vehicles=8 * setup.followers)
    per_test[name] = [platoon_metrics(tr, scenario) for tr in res.traces]
  out = []
  for n, s in enumerate(setup.scales):
    rec: dict = {"s": s, "gains": setup.gains(s), "tests": {}}
    ok = True
    for name, ms in per_test.items():
      m = ms[n]
      amps = [f["amplification"] for f in m["followers"]]
      steady = [f["steady_oscillation_mps"] for f in m["followers"]]
      t = {"amplification": amps, "max_amplification": _max(amps), "collision": bool(m["collision"])}
      ok &= not t["collision"] and all(a is not None and a <= MAX_AMPLIFICATION for a in amps)
      if name == "oscillation":
        amp = [None if x is None else x / 2.0 for x in steady]
        t.update({"steady_oscillation_mps": steady, "steady_amplitude_mps": amp, "max_steady_amplitude_mps": _max(amp)})
        ok &= all(a is not None and a < MAX_STEADY_AMPLITUDE_MPS for a in amp)
      rec["tests"][name] = t
    rec["max_amplification"] = _max([t["max_amplification"] for t in rec["tests"].values()])
    rec["collision"] = any(t["collision"] for t in rec["tests"].values())
    rec["meets_criteria"] = bool(ok)
    out.append(rec)
  return out


def _max(xs) -> float | None:
  vals = [x for x in xs if x is not None and math.isfinite(x)]
  return float(max(vals)) if vals else None


def choose(curve: list[dict]) -> tuple[dict | None, dict | None]:
  """(the smallest s meeting every criterion or None, the best candidate by worst-case amplification)."""
  tuned = next((r for r in curve if r["meets_criteria"]), None)
  ranked = [r for r in curve if not r["collision"] and r["max_amplification"] is not None]
  best = min(ranked, key=lambda r: (r["max_amplification"], r["s"])) if ranked else None
  return tuned, best


def scales_text(scales) -> str:
  arr = np.asarray(scales)
  return f"{arr.min():g}..{arr.max():g} ({len(arr)} values)"
