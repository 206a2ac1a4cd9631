"""The paper's SS indices by definition vs their closed forms, on ideal chains and real runs; the other metrics."""
import json
import math

import numpy as np
import pytest

from selfdrive.controls.lib.planners.base import interpolate_plan
from tools.analysis.outputs import dumps, number
from tools.analysis.string_stability import (
  PEAK_TOLERANCE_MPS,
  SIGN_TOLERANCE_MPS,
  i_linear_closed,
  index_definition,
  peak_time,
  segment_platoon,
  settling_time,
  surrogate_speed_change,
)
from tools.sim.scenarios import Oscillation, Sine

DT_HAT = 0.05


def ideal_chain(k: float, tau: float, followers: int, scenario, duration: float, delta: float = 4.0):
  """Followers that track their plan perfectly (v_ego = v_target) with the paper's pure linear law and a
  constant k, on the planner's 20 Hz grid: v_target(n) = v_lead(n) + k (gap(n) - delta - tau v_lead(n)),
  gap(n+1) = gap(n) + (v_lead(n) - v(n)) dt_hat. Starts in equilibrium."""
  t = np.arange(0.0, duration, DT_HAT)
  speeds = [np.array([scenario.speed(x) for x in t])]
  for _ in range(followers):
    lead, v = speeds[-1], np.empty_like(t)
    gap = delta + tau * lead[0]
    for n in range(len(t)):
      v[n] = lead[n] + k * (gap - delta - tau * lead[n])
      gap += (lead[n] - v[n]) * DT_HAT
    speeds.append(v)
  return t, speeds


def chain_indices(k, tau, followers=5, scenario=None, duration=200.0):
  """[(I_definition, I_closed, sign conditions hold, the closed form's exact excess)] for every follower and
  phase of an ideal chain. The linear law gives dv_target = (1 - k tau) dv_lead + k sum v_rel dt exactly, so
  when dv_target goes the leader's way, I_closed - I_definition = 2k / |dv_lead| * (sum of |v_rel| dt over
  the samples where v_rel points against the leader's direction)."""
  scenario = scenario or Oscillation()
  t, speeds = ideal_chain(k, tau, followers, scenario, duration)
  segs = segment_platoon(t, speeds, scenario.phases)
  out = []
  for j in range(1, followers + 1):
    for sg in segs[j]:
      x = speeds[j]
      i_x = sg.i_t1 + peak_time(sg.direction * x[sg.i_t1:sg.i_end], 0.0)
      idx, dv_x, dv_lead = index_definition(x, speeds[j - 1], sg.i_t1, i_x)
      closed = i_linear_closed(speeds[j - 1], x, sg.i_t1, i_x, k, tau, DT_HAT, dv_lead)
      rel = sg.direction * (speeds[j - 1][sg.i_t1:i_x] - x[sg.i_t1:i_x])
      excess = 2 * k / abs(dv_lead) * np.sum(-rel[rel < 0]) * DT_HAT
      out.append((idx, closed, bool(np.all(rel >= -SIGN_TOLERANCE_MPS)) and sg.direction * dv_x >= 0, excess))
  return out


K = 1.0   # 1/s; tau sweeps k tau (a 1 s response keeps each phase inside the oscillation's 15 s hold)


@pytest.mark.parametrize("k_tau", [0.0, 0.2, 0.36, 0.7, 0.9])
def test_ideal_chain_definition_equals_closed_form_and_is_not_positive(k_tau):
  # The linear law makes dv_target = (1 - k tau) dv_lead + k sum v_rel dt exactly; with v_rel and dv_target in
  # the leader's direction (they are, for 0 <= k tau < 1) the closed form IS the definition, and the gap can
  # grow at most by tau dv_lead over the window: I <= 0. (0.36 is the Civic's k tau at 25 m/s.)
  for idx, closed, signs, excess in chain_indices(K, k_tau / K):
    assert signs
    assert closed - idx == pytest.approx(excess, abs=1e-12)   # the identity, to rounding
    assert excess < 1e-4                                      # only a previous phase's leftover, if any
    assert idx <= 1e-9 and closed <= 1e-9


def test_k_tau_1_is_the_boundary_where_the_planner_step_shows():
  # At k tau = 1 v_target = k (gap - delta) has no direct v_lead term: the follower turns one 50 ms planner
  # step after its leader, which has then already lost a dt_hat = 0.025 m/s: I = 0.025 / (5 - 0.025).
  res = chain_indices(K, 1.0 / K)
  assert max(r[0] for r in res) == pytest.approx(0.5 * DT_HAT / (5.0 - 0.5 * DT_HAT), rel=1e-3)
  assert all(r[2] and r[1] - r[0] == pytest.approx(r[3], abs=1e-12) for r in res)


@pytest.mark.parametrize("k_tau", [1.5, 2.0])
def test_ideal_chain_above_k_tau_1_reacts_the_wrong_way_and_the_time_domain_index_sees_it(k_tau):
  # For 1 < k tau <= 2 the planner is stable in the frequency domain (|G(jw)| <= 1, the paper's appendix) but
  # its zero is non-minimum-phase: at the lead's turn from hold to ramp-down the follower first SPEEDS UP,
  # peaking above the lead's top speed by (a/k)(k tau - 1 - ln k tau) (continuous time, a = 0.5 m/s^2). The
  # time-domain index compares peaks (an L-infinity measure), so it is > 0 here; it is <= 0 exactly for
  # 0 <= k tau <= 1, where the planner's impulse response (1 - k tau) delta + k^2 tau e^(-kt) is not negative.
  t, speeds = ideal_chain(K, k_tau / K, 1, Oscillation(), 200.0)
  overshoot = speeds[1].max() - 30.0
  expected = 0.5 / K * (k_tau - 1 - math.log(k_tau))
  assert expected <= overshoot <= expected + 0.5 * DT_HAT   # + at most one planner step of the lead's ramp
  first_acceleration = chain_indices(K, k_tau / K, followers=1)[0]
  assert first_acceleration[0] > 0 and first_acceleration[1] > 0


@pytest.mark.parametrize("k_tau", [-0.3, 2.5, 3.0])
def test_ideal_chain_outside_0_2_amplifies(k_tau):
  res = chain_indices(K, k_tau / K)
  assert max(r[0] for r in res) > 0.05 and max(r[1] for r in res) > 0.05


@pytest.mark.parametrize("k_tau,stable", [(0.36, True), (1.0, True), (1.5, True), (1.9, True), (2.5, False),
                                          (3.0, False), (-0.2, False)])
def test_sine_swing_ratio_is_the_frequency_response_bound_at_k_tau_2(k_tau, stable):
  # The per-phase amplification on a steady sine is |G(jw)| = |(k + j(1 - k tau) w) / (k + j w)|: <= 1 iff
  # 0 <= k tau <= 2, the paper's frequency-domain condition (the 20 Hz planner moves it slightly below 2).
  k, sine = 0.5, Sine()
  t, speeds = ideal_chain(k, k_tau / k, 2, sine, 320.0)
  segs = segment_platoon(t, speeds, sine.phases)
  from tools.analysis.string_stability import swing
  p = len(segs[0]) - 3   # a late, steady half period
  ratio = swing(speeds[1], segs[1], p) / swing(speeds[0], segs[0], p)
  w = 2 * math.pi * sine.frequency_hz
  gain = abs((k + 1j * (1 - k_tau) * w) / (k + 1j * w))
  assert ratio == pytest.approx(gain, rel=0.01)
  assert (ratio <= 1.0) == stable


def test_surrogate_closed_form_is_the_planners_update():
  # The MPC/IDM index's closed form sums the update the planner really runs (interpolate_plan, dt_hat = 0.05 s
  # over dt_p = 0.2 s): the same speed change to float precision, for any a_target sequence and start state.
  rng = np.random.default_rng(3)
  a_target, a_start0 = rng.normal(0.0, 0.5, 200), 0.3
  v, a = 0.0, a_start0
  for a_t in a_target:
    v, a = interpolate_plan(v, a, a_t, DT_HAT, 0.2)
  assert surrogate_speed_change(a_target, a_start0, DT_HAT, 0.2) == pytest.approx(v, abs=1e-12)


def test_turning_points_and_windows_on_a_hand_made_platoon():
  t = np.arange(0.0, 100.0, 0.01)
  lead = np.interp(t, [0, 20, 30, 45, 55], [25, 25, 30, 30, 25])
  f1 = np.interp(t, [0, 21, 33, 40, 47, 60, 70], [25, 25, 30.5, 30, 30, 24.6, 25])
  segs = segment_platoon(t, [lead, f1], Oscillation().phases)
  assert [s.name for s in segs[1]] == ["acceleration", "deceleration"]
  assert t[segs[0][0].i_turn] == pytest.approx(45.0)        # the lead leaves its plateau at 45 s
  assert t[segs[1][0].i_t1] == pytest.approx(20.0)          # everyone reacts from the disturbance's begin
  assert t[segs[1][0].i_turn] == pytest.approx(33.0)        # follower's overshoot peak
  assert t[segs[1][1].i_t1] == pytest.approx(45.0)          # its deceleration window opens at the lead's turn
  assert t[segs[1][1].i_turn] == pytest.approx(60.0)        # its undershoot trough
  idx, dv_x, dv_lead = index_definition(f1, lead, segs[1][0].i_t1, segs[1][0].i_turn)
  assert (dv_x, dv_lead) == pytest.approx((5.5, 5.0)) and idx == pytest.approx(0.1)
  # a quantization blip at the end of a plateau does not move T1 + dT
  x = np.full(1000, 30.0)
  x[:100] = np.linspace(25, 30, 100)
  x[900] = 30.0 + PEAK_TOLERANCE_MPS / 2
  assert peak_time(x, PEAK_TOLERANCE_MPS) == 99


def test_settling_time():
  t = np.arange(0.0, 60.0, 0.01)
  v = 25.0 + 0.5 * np.exp(-(t - 10.0).clip(0) / 3.0) * (t >= 10.0)   # 25.5 at 10 s, decays
  t_in = 10.0 + 3.0 * math.log(0.5 / 0.1)                              # |v - 25| < 0.1 from here on
  assert settling_time(t, v, 25.0, 10.0) == pytest.approx(t_in - 10.0, abs=0.02)
  v2 = v.copy()
  v2[(t > 20) & (t < 20.5)] = 25.3        # leaves the band again before 10 s passed: settles after the bump
  assert settling_time(t, v2, 25.0, 10.0) == pytest.approx(10.5, abs=0.02)
  late = v + 0.2 * (t > 55)               # leaving the band again before the end: not settled after all
  assert math.isnan(settling_time(t, late, 25.0, 10.0))
  quiet_first = np.where((t > 30) & (t < 31), 25.3, 25.0)   # at its old speed for 20 s, then the wave arrives
  assert settling_time(t, quiet_first, 25.0, 10.0) == pytest.approx(21.0, abs=0.02)
  assert math.isnan(settling_time(t, v + 0.2, 25.0, 10.0))              # never inside the band
  assert math.isnan(settling_time(t[:500], v[:500], 25.0, 0.0))        # a run shorter than the 10 s hold


def test_strict_json_has_no_nan_and_says_why():
  rec = {}
  number(rec, "settling_time_s", float("nan"), "did not settle")
  number(rec, "amplification", 1.02, "unused")
  text = dumps({"followers": [rec, {"x": float("inf"), "y": np.float64("nan"), "z": [float("nan"), 1.0]}]})
  data = json.loads(text)   # strict: NaN/Infinity would not even be valid JSON for most readers
  assert "NaN" not in text and "Infinity" not in text
  assert data["followers"][0] == {"settling_time_s": None, "amplification": 1.02,
                                  "null_reasons": {"settling_time_s": "did not settle"}}
  assert data["followers"][1]["x"] is None and data["followers"][1]["null_reasons"]["x"] == "non-finite value (inf)"
  assert data["followers"][1]["z"] == [None, 1.0]
