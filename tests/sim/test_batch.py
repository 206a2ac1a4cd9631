"""The batch engine against the lockstep engine (the contract of #14), per-member configuration, bad members,
divergence. Short scenarios: the lockstep side is the slow one."""
from __future__ import annotations

import math

import numpy as np
import pytest

from tools.analysis.string_stability import platoon_metrics
from tools.sim.batch import PlatoonMember, simulate
from tools.sim.batch.members import engage_tick
from tools.sim.lockstep import Platoon, VehicleConfig
from tools.sim.scenarios import make_scenario
from tools.sim.simulated_civic import ActuatorModel, RadarModel

SHORT = {
  "oscillation": ({"t_start": 2.0, "hold_s": 2.0, "accel": 1.0, "decel": 1.0}, 20.0),
  "sine": ({"t_start": 2.0, "frequency_hz": 0.25, "amplitude": 2.0}, 14.0),
  "stop-and-go": ({"v0": 8.0, "t_start": 2.0, "decel": 2.0, "stand_s": 1.0, "accel": 2.0}, 18.0),
}
MIXED = [VehicleConfig("linear"), VehicleConfig("idm", actuator=ActuatorModel(0.8, 0.3, 0.0)),
         VehicleConfig("mpc", "fast"), VehicleConfig("linear", "kp_x2", actuator=ActuatorModel(1.2, 0.0, 0.1)),
         VehicleConfig("mpc", overrides={"longitudinalTuning.kf": 2.0, "computeGbScale": 3.5})]
TOL = {"linear": 1e-6, "idm": 1e-6, "mpc": 1e-3}


def both(scenario, configs, duration):
  lockstep = Platoon(scenario, configs, duration).run()
  batch = simulate([PlatoonMember(scenario, configs)], duration, traces=True, workers=1)
  return lockstep, batch


@pytest.mark.parametrize("name", sorted(SHORT))
def test_batch_equals_lockstep_on_a_mixed_platoon(name):
  params, duration = SHORT[name]
  scenario = make_scenario(name, **params)
  lockstep, batch = both(scenario, MIXED, duration)
  traces = batch.traces[0]
  for i, (fl, fb, cfg) in enumerate(zip(lockstep.followers, traces.followers, MIXED), start=1):
    dv = np.max(np.abs(fl["v"] - fb["v"]))
    # every follower behind an MPC sees its error too: the platoon's worst planner sets the bound
    tol = max(TOL[c.planner] for c in MIXED[:i])
    assert dv <= tol, f"{name}: follower {i} ({cfg.planner}): max |v_batch - v_lockstep| = {dv:.3g} m/s"
    assert np.array_equal(fl["enabled"], fb["enabled"]), f"follower {i}: engagement ticks differ"
  assert np.max(np.abs(lockstep.followers[0]["v"] - traces.followers[0]["v"])) == 0.0   # linear: bit for bit
  m_ls, m_b = platoon_metrics(lockstep, scenario), platoon_metrics(traces, scenario)
  for a, b in zip(m_ls["followers"], m_b["followers"]):
    assert b["amplification"] == pytest.approx(a["amplification"], rel=1e-3)
  # the streaming metrics (no traces) are the same numbers
  for a, b in zip(m_b["followers"], batch.metrics[0]):
    assert b["max_abs_dv_mps"] == pytest.approx(a["max_abs_dv_mps"], abs=1e-12)
    assert b["min_spacing_m"] == pytest.approx(a["min_spacing_m"], abs=1e-12)
    assert b["amplification"] == pytest.approx(a["amplification"], rel=1e-12)


def test_sim_switch_equals_lockstep():
  """The sim switch no-plan-accel-limits on the batch engine is the lockstep wrapper's: the same plan limits at the
  same ticks, bit for bit (linear, fork and paper variants, and the MPC within its tolerance); it did act."""
  params, duration = SHORT["oscillation"]
  sc = make_scenario("oscillation", **params)
  wide = ("no-plan-accel-limits",)
  configs = [VehicleConfig("linear", switches=wide),
             VehicleConfig("linear", overrides={"plannerParams.linearVariant": "paper"}, switches=wide),
             VehicleConfig("mpc", switches=wide)]
  lockstep, batch = both(sc, configs, duration)
  plain = simulate([PlatoonMember(sc, [VehicleConfig("linear")])], duration, traces=True, workers=1).traces[0]
  for i, (fl, fb) in enumerate(zip(lockstep.followers, batch.traces[0].followers), start=1):
    assert np.max(np.abs(fl["v"] - fb["v"])) <= max(TOL[c.planner] for c in configs[:i]), f"follower {i}"
    assert np.array_equal(fl["a_max"], fb["a_max"]) and np.array_equal(fl["a_min"], fb["a_min"]), f"follower {i}"
  assert np.max(np.abs(batch.traces[0].followers[0]["v"] - lockstep.followers[0]["v"])) == 0.0
  assert np.max(batch.traces[0].followers[0]["a_max"]) == 2.0 > np.max(plain.followers[0]["a_max"])   # it acted
  assert batch.kernels == ["numpy"]    # the compiled kernel runs no sim switches: auto takes the NumPy tick
  with pytest.raises(ValueError, match="follower 1: sim switches"):
    simulate([PlatoonMember(sc, configs[:1])], duration, workers=1, kernel="numba")
  with pytest.raises(ValueError, match=r"^member 1, follower 1: unknown sim switch 'no-limits'"):
    simulate([PlatoonMember(sc, [VehicleConfig("linear", switches=("no-limits",))])], duration, workers=1)


def test_members_each_with_their_own_configuration():
  """Every member differs (gains, S, planner, actuator, scenario): each equals its own lockstep run, in one batch."""
  params, duration = SHORT["oscillation"]
  osc, sine = make_scenario("oscillation", **params), make_scenario("sine", **SHORT["sine"][0])
  members = [PlatoonMember(osc, [VehicleConfig(overrides={"computeGbScale": 2.5}), VehicleConfig("idm")]),
             PlatoonMember(sine, [VehicleConfig(overrides={"longitudinalTuning.kpV": [2.0, 1.0, 0.6]})]),
             PlatoonMember(osc, [VehicleConfig("linear", "p_only", actuator=ActuatorModel(0.6, 0.5, 0.2))] * 2)]
  batch = simulate(members, duration, traces=True, workers=1)
  assert len({round(m[0]["max_abs_dv_mps"], 6) for m in batch.metrics}) == 3   # they did differ
  for m, tr in zip(members, batch.traces):
    ls = Platoon(m.scenario, m.followers, duration).run()
    for fl, fb in zip(ls.followers, tr.followers):
      assert np.max(np.abs(fl["v"] - fb["v"])) <= 1e-6


def test_chunks_and_workers_do_not_change_results():
  params, duration = SHORT["stop-and-go"]
  sc = make_scenario("stop-and-go", **params)
  members = [PlatoonMember(sc, [VehicleConfig(overrides={"computeGbScale": s})] * 3, seed=b,) for b, s in
             enumerate((2.5, 3.0, 3.5, 4.0))]
  one = simulate(members, 6.0, workers=1)
  split = simulate(members, 6.0, workers=2, chunk_vehicles=5)
  assert one.metrics == split.metrics


def test_radar_noise_is_seeded_per_member():
  params, _ = SHORT["oscillation"]
  sc = make_scenario("oscillation", **params)
  noisy = [VehicleConfig(radar=RadarModel(0.5, 0.2, 0.1))] * 2
  a = simulate([PlatoonMember(sc, noisy, seed=7), PlatoonMember(sc, noisy, seed=8)], 8.0, workers=1)
  b = simulate([PlatoonMember(sc, noisy, seed=8)], 8.0, workers=1)
  assert a.metrics[1] == b.metrics[0]            # the same seed, alone or in a batch
  assert a.metrics[0] != a.metrics[1]            # another seed, other noise
  clean = simulate([PlatoonMember(sc, [VehicleConfig()] * 2)], 8.0, workers=1)
  assert clean.metrics[0] != a.metrics[0]


@pytest.mark.parametrize("member, message", [
  (lambda sc: PlatoonMember(sc, [VehicleConfig(), VehicleConfig(actuator=ActuatorModel(lag_s=-1.0))]),
   r"^member 2, follower 2: actuator_lag: -1.0; expected a finite number in \[0, 10\]$"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig(overrides={"computeGbScale": -3.0})]),
   r"^member 2, follower 1: CarParams computeGbScale: must be > 0, got -3$"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig(overrides={"longitudinalTuning.kpx": 1.0})]),
   r"^member 2, follower 1: unknown CarParams field 'kpx'"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig("nope")]), r"^member 2, follower 1: unknown planner 'nope'"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig(radar=RadarModel(dropout=1.5))]),
   r"^member 2, follower 1: radar_dropout: 1.5; expected"),
  (lambda sc: PlatoonMember(sc, []), r"^member 2: followers: expected a non-empty list"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig()], seed=-1), r"^member 2: seed: -1; expected an integer >= 0$"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig()], engage_at_s=-1.0), r"^member 2: engage_at_s: -1.0; expected"),
  (lambda sc: PlatoonMember(sc, [VehicleConfig()], initial_gaps_m=[0.0]), r"^member 2, follower 1: initial_gaps_m"),
  (lambda sc: PlatoonMember("not a scenario", [VehicleConfig()]), r"^member 2: scenario: 'not a scenario' has no"),
])
def test_an_invalid_member_is_rejected_before_the_run(member, message):
  sc = make_scenario("oscillation")
  with pytest.raises(ValueError, match=message):
    simulate([PlatoonMember(sc, [VehicleConfig()]), member(sc)], 10.0, workers=1)


def test_a_diverging_member_is_flagged_and_the_others_run_on():
  """A follower that starts inside its leader (collision) and one whose actuator is absurdly strong and delayed
  (it oscillates until it stops and is rear-ended or runs into its leader): flagged, the healthy member unchanged."""
  params, duration = SHORT["oscillation"]
  sc = make_scenario("oscillation", **params)
  healthy = PlatoonMember(sc, [VehicleConfig()] * 2)
  crash = PlatoonMember(sc, [VehicleConfig(), VehicleConfig()], initial_gaps_m=[30.0, 0.5],
                        initial_speeds_mps=[25.0, 35.0])
  wild = PlatoonMember(sc, [VehicleConfig(actuator=ActuatorModel(10.0, 0.0, 2.0))] * 2)
  res = simulate([crash, healthy, wild], duration, workers=1)
  alone = simulate([healthy], duration, workers=1)
  assert res.collision[0] and res.metrics[0][1]["collision"] and not res.metrics[0][0]["collision"]
  assert not res.collision[1] and not res.diverged[1]
  assert res.metrics[1] == alone.metrics[0]
  assert all(math.isfinite(f["max_abs_dv_mps"]) for f in res.metrics[1])


def test_non_finite_states_are_flagged_diverged():
  """NaN in a member's state (a broken scenario speed) flags it diverged; nothing raises."""
  class Broken:
    disturbance_end = 5.0

    def speed(self, t):
      return 20.0 if t < 3.0 else math.nan
  good = make_scenario("oscillation")
  res = simulate([PlatoonMember(Broken(), [VehicleConfig()] * 2), PlatoonMember(good, [VehicleConfig()])], 6.0,
                 workers=1)
  assert res.diverged[0] and not res.diverged[1]


def test_engagement_tick_follows_the_button():
  assert engage_tick(1.0) == 120    # SET held 1.0-1.2 s, SCM_BUTTONS every 4th tick: released seen at 1.2 s
  assert engage_tick(2.01) == 224


def test_cli_batch_engine_writes_the_lockstep_outputs_and_no_rlogs(tmp_path):
  import json

  import pyarrow.parquet as pq

  from tools.sim.cli import main
  from tools.sim.traces import COLUMNS
  args = ["--followers", "2", "--duration", "26", "--no-plots", "--scenario", "sine"]   # the sine starts at 20 s
  assert main([*args, "--engine", "batch", "--out", str(tmp_path / "b")]) == 0
  assert main([*args, "--out", str(tmp_path / "l")]) == 0
  mb, ml = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("b", "l"))
  for fb, fl in zip(mb["followers"], ml["followers"]):
    assert fb["amplification"] == pytest.approx(fl["amplification"], rel=1e-9)
    assert fb["max_abs_dv_mps"] == pytest.approx(fl["max_abs_dv_mps"], abs=1e-9)
  assert not list((tmp_path / "b").glob("vehicle*")) and list((tmp_path / "l").glob("vehicle1"))
  tb, tl = (pq.read_table(tmp_path / d / "traces.parquet").to_pydict() for d in ("b", "l"))
  assert list(tb) == ["t_s", "vehicle", *COLUMNS] == list(tl)
  assert len(tb["t_s"]) == 3 * 2600 and sorted(set(tb["vehicle"])) == [0, 1, 2]
  assert np.nanmax(np.abs(np.array(tb["v_mps"]) - np.array(tl["v_mps"]))) <= 1e-6
  assert json.loads((tmp_path / "b" / "config.json").read_text())["engine"] == "batch"
