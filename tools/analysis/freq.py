"""Frequency response of a platoon: the lead's speed sine-swept, each follower's speed fitted against its leader's,
beside the planner-only transfer function and a linearised closed-loop model.

Simulation. For each frequency f the lead drives v0 + A sin(2 pi f (t - t_start)), A = min(A_MAX, A_PEAK / (2 pi f))
so the lead's peak acceleration A_PEAK stays well inside the followers' plan limits (A_CRUISE_MAX 0.65 m/s^2 at
25 m/s, A_CRUISE_MIN -0.5): the loop stays linear. Gain and phase of follower i against its leader i - 1 are
least-squares fits of v = c + a sin + b cos over whole periods after the transient (TRANSIENT_PERIODS periods
and at least TRANSIENT_S after the sine starts), i.e. the first harmonic.

Planner-only (REFERENCE §1): the linear planner's v_target against v_lead with v_ego = v_target,
G_p(jw) = (j (1 - k tau) w + k) / (j w + k).

Linearised closed loop (the linear planner, plannerParams.linearVariant = paper, PI; around the cruise speed v0,
inside every limit). With the gap error e_d = d - delta - tau v_l and d' = v_l - v:
  planner      v_t = v_l + k e_d                  (k = k(v0) of linearKV; the runaway clamp inactive)
  Algorithm 1  v_pid = v_t                         (small rates: never at the plan's acceleration limits)
  PI           u = (k_p + k_i / s) (v_pid - v)     (k_p(v0), k_i(v0) of the gain tables)
  actuator     a = K u, K = strength c / S          (gb = u / S; ACCEL_COMMAND = c gb; a = strength ACCEL_COMMAND)
  car          s V = A
so s V = K C(s) [V_l (1 - k tau + k / s) - V (1 + k / s)], C(s) = (k_p s + k_i) / s, and
  G(s) = V / V_l = K (k_p s + k_i) ((1 - k tau) s + k) / (s^3 + K (k_p s + k_i) (s + k)).
G -> G_p as K -> infinity. c: the Bosch map's slope, 2.0 / 0.6 m/s^2 per gb for gas and 3.5 for brake; the
car cruises at u ~ 0 (no drag in the simulated car), so a sine in u sees gas half the time and brake the other
half: the first harmonic of that piecewise-linear map has the mean slope c = (3.333 + 3.5) / 2 (a describing
function).

Timing (the sampled-data stack, tools/sim/batch/engine.py): the model above alone is within 2.4 % of the
simulated gain from 0.02 to 0.2 Hz but lags it by up to 4 degrees at 0.2 Hz; the stack's sample-and-holds and
one-tick hand-overs are pure delays of half a hold period (a zero-order hold's phase) plus the hand-over:
  plan     T_p = RADAR_PERIOD dt / 2 = 25 ms: the radar scan and the plan at 20 Hz, held between plans;
           on v_t, both its lead and its gap term
  measure  T_m = WHEEL_SPEEDS period dt / 2 = 10 ms: the wheel speeds at 50 Hz, held; on v in the PI error
  command  T_c = ACC_PERIOD dt / 2 + dt = 20 ms: ACC_CONTROL at 50 Hz, held, heard by the car a tick later
With them, s V = K C e^{-s T_c} [e^{-s T_p} (V_l (1 - k tau + k / s) - (k / s) V) - e^{-s T_m} V], i.e.
  G(s) = K C e^{-s (T_c + T_p)} (1 - k tau + k / s) / (s + K C e^{-s T_c} (e^{-s T_p} k / s + e^{-s T_m})),
which is what closed_loop_model_gain reports (the timing-free G as closed_loop_model_gain_no_timing).
Measured on the paper variant (tests/sweep/test_freq.py, README "Frequency response"): within 1.7 % in gain and
1 degree in phase from 0.02 to 0.2 Hz. Quantization (0.01 km/h wheel speeds, 0.01 m/s^2 ACCEL_COMMAND) is well
below the fitted amplitudes (>= 0.06 m/s at 0.2 Hz) and is not modelled.
The fork's planner (plannerParams.linearVariant = fork) is NOT linear at equilibrium (a third of the slope
behind s_des): the model describes only the paper variant; the MPC and IDM have no closed-form model here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from selfdrive.car.honda.values import ACCEL_GB_BP, ACCEL_GB_V
from selfdrive.common.realtime import DT_CTRL

A_MAX_MPS = 1.0             # sine amplitude cap (m/s)
A_PEAK_MPS2 = 0.2           # the lead's peak acceleration (m/s^2)
V0_MPS = 25.0
T_START_S = 20.0
TRANSIENT_PERIODS = 1
TRANSIENT_S = 40.0          # the slowest closed-loop pole's time constant is ~ 1 / k = 5 s at 25 m/s
FIT_PERIODS = 2             # at least this many whole periods fitted
C_GAS = (ACCEL_GB_V[2] - ACCEL_GB_V[1]) / (ACCEL_GB_BP[2] - ACCEL_GB_BP[1])   # m/s^2 per gb
C_BRAKE = (ACCEL_GB_V[1] - ACCEL_GB_V[0]) / (ACCEL_GB_BP[1] - ACCEL_GB_BP[0])
C_MEAN = (C_GAS + C_BRAKE) / 2.0


def amplitude(f_hz: float) -> float:
  return min(A_MAX_MPS, A_PEAK_MPS2 / (2 * math.pi * f_hz))


def fit_start_s(f_hz: float) -> float:
  return T_START_S + max(TRANSIENT_PERIODS / f_hz, TRANSIENT_S)


def duration_s(f_hz: float) -> float:
  return fit_start_s(f_hz) + FIT_PERIODS / f_hz


def first_harmonic(t: np.ndarray, v: np.ndarray, f_hz: float, t_from: float) -> complex:
  """The complex amplitude a + jb... of v's component at f_hz, fitted over the whole periods from t_from on:
  v ~ c + Re(X e^{j w t}) (least squares)."""
  period = 1.0 / f_hz
  n = int((t[-1] - t_from) / period)
  if n < 1:
    raise ValueError(f"{f_hz:g} Hz: no whole period after {t_from:g} s (the run ends at {t[-1]:g} s)")
  m = (t >= t_from) & (t < t_from + n * period)
  w = 2 * math.pi * f_hz
  basis = np.column_stack([np.ones(m.sum()), np.cos(w * t[m]), -np.sin(w * t[m])])
  coef, *_ = np.linalg.lstsq(basis, v[m], rcond=None)
  return complex(coef[1], coef[2])


def planner_only_gain(f_hz, k: float, tau: float):
  w = 2 * np.pi * np.asarray(f_hz, float)
  return np.abs((1j * (1 - k * tau) * w + k) / (1j * w + k))


def stack_delays() -> dict[str, float]:
  """The stack's pure delays (s) in the loop (module doc, Timing)."""
  from tools.sim.batch.engine import ACC_PERIOD
  from tools.sim.civic_can import PERIODS
  from tools.sim.simulated_civic import RADAR_PERIOD
  return {"plan_s": RADAR_PERIOD * DT_CTRL / 2, "measure_s": PERIODS["WHEEL_SPEEDS"] * DT_CTRL / 2,
          "command_s": ACC_PERIOD * DT_CTRL / 2 + DT_CTRL}


NO_DELAYS = {"plan_s": 0.0, "measure_s": 0.0, "command_s": 0.0}


@dataclass
class LinearLoop:
  """The linearised loop's parameters at the cruise speed (see the module doc)."""
  k: float               # 1/s, planner gain
  tau: float             # s, time headway
  kp: float
  ki: float
  K: float               # strength c / S
  delays: dict = field(default_factory=lambda: dict(NO_DELAYS))   # plan_s, measure_s, command_s

  def response(self, f_hz) -> np.ndarray:
    s = 2j * np.pi * np.asarray(f_hz, float)
    d = {**NO_DELAYS, **self.delays}
    plan, measure, command = (np.exp(-s * d[k]) for k in ("plan_s", "measure_s", "command_s"))
    KC = self.K * (self.kp * s + self.ki) / s * command
    return KC * plan * (1 - self.k * self.tau + self.k / s) / (s + KC * (plan * self.k / s + measure))

  def gain(self, f_hz) -> np.ndarray:
    return np.abs(self.response(f_hz))

  def phase_deg(self, f_hz) -> np.ndarray:
    return np.degrees(np.angle(self.response(f_hz)))

  @classmethod
  def from_car_params(cls, CP, strength: float = 1.0, v0: float = V0_MPS, delays: dict | None = None) -> LinearLoop:
    pp, lt = CP.plannerParams, CP.longitudinalTuning
    k = float(np.interp(v0, list(pp.linearKBP), list(pp.linearKV)))
    return cls(k, float(pp.linearTimeHeadway), float(np.interp(v0, list(lt.kpBP), list(lt.kpV))),
               float(np.interp(v0, list(lt.kiBP), list(lt.kiV))), strength * C_MEAN / float(CP.computeGbScale),
               dict(NO_DELAYS if delays is None else delays))


def sine_lead(f_hz: float):
  from tools.sim.scenarios import make_scenario
  return make_scenario("sine", v0=V0_MPS, amplitude=amplitude(f_hz), frequency_hz=f_hz, t_start=T_START_S)


def simulate_response(configs: list, freqs: list[float], workers: int | None = None) -> list[dict]:
  """Per frequency: per follower gain and phase (deg) against its leader; the whole platoon runs each sine."""
  from tools.sim.batch import PlatoonMember, simulate
  members = [PlatoonMember(sine_lead(f), list(configs)) for f in freqs]
  # one chunk: the batch engine's cost is mostly per tick, so every frequency shares each tick
  res = simulate(members, max(duration_s(f) for f in freqs), traces=True, workers=workers)
  out = []
  for f, tr in zip(freqs, res.traces):
    t0 = fit_start_s(f)
    speeds = [tr.lead_v] + [fl["v"] for fl in tr.followers]
    X = [first_harmonic(tr.t, v, f, t0) for v in speeds]
    out.append({"frequency_hz": f, "amplitude_mps": amplitude(f), "collision": bool(tr.collision),
                "gain": [abs(X[i]) / abs(X[i - 1]) for i in range(1, len(X))],
                "phase_deg": [math.degrees(np.angle(X[i] / X[i - 1])) for i in range(1, len(X))]})
  return out
