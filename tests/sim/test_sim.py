"""Simulator: determinism, planners through the oscillation, the paper's directions, the CAN path."""
from dataclasses import replace

import numpy as np
import pytest

from tests.conftest import shared_data
from tools.analysis.string_stability import platoon_metrics
from tools.lib.logreader import LogReader
from tools.sim.lockstep import Platoon, VehicleConfig
from tools.sim.scenarios import Oscillation, RecordedLead
from tools.sim.simulated_civic import ActuatorModel, RadarModel

# The paper's oscillation, compressed in time so the suite stays fast: 25 -> 30 -> 25 m/s.
SHORT = Oscillation(t_start=5.0, hold_s=8.0)
SHORT_DURATION = 55.0


def run(configs, scenario=SHORT, duration=SHORT_DURATION, **kw):
  return Platoon(scenario, configs, duration, **kw).run()


def test_deterministic_byte_identical_logs(tmp_path):
  cfgs = [VehicleConfig("mpc", radar=RadarModel(0.1, 0.05, 0.05)), VehicleConfig()]
  for d in ("a", "b"):
    run(cfgs, duration=12.0, seed=7, log_root=tmp_path / d)
  files_a = sorted((tmp_path / "a").rglob("rlog.zst"))
  assert len(files_a) == 2
  for fa in files_a:
    fb = tmp_path / "b" / fa.relative_to(tmp_path / "a")
    assert fa.read_bytes() == fb.read_bytes(), fa
  run(cfgs, duration=12.0, seed=8, log_root=tmp_path / "c")   # another seed: other radar noise
  assert (tmp_path / "c" / files_a[0].relative_to(tmp_path / "a")).read_bytes() != files_a[0].read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["linear", "mpc", "idm"])
def test_every_planner_follows_the_oscillation_without_collision(planner):
  # The full default oscillation: the paper-grid MPC (2 s horizon) responds slowly, by design.
  r = run([VehicleConfig(planner)], scenario=Oscillation(), duration=100.0)
  assert not r.collision
  m = platoon_metrics(r, Oscillation())
  f = r.followers[0]
  assert f["enabled"][200:].all()                     # engaged from the SET press on
  assert np.max(f["v"]) > 28.0 and f["v"][-1] == pytest.approx(25.0, abs=2.0)
  assert m["followers"][0]["min_time_gap_s"] > 0.8


@pytest.mark.slow
def test_weak_actuator_amplifies_more_than_strong():
  weak = platoon_metrics(run([VehicleConfig(actuator=ActuatorModel(0.6)) for _ in range(3)]), SHORT)
  strong = platoon_metrics(run([VehicleConfig(actuator=ActuatorModel(1.2)) for _ in range(3)]), SHORT)
  w = [f["amplification"] for f in weak["followers"]]
  s = [f["amplification"] for f in strong["followers"]]
  assert all(a > b for a, b in zip(w, s)), (w, s)
  assert weak["followers"][-1]["max_abs_dv_mps"] > strong["followers"][-1]["max_abs_dv_mps"]
  assert max(w) > 1.0 and not weak["string_stable"]
  assert weak["followers"][0]["overshoot_mps"] > strong["followers"][0]["overshoot_mps"]


def test_corrupted_acc_checksums_are_ignored_by_the_car_and_counted():
  platoon = Platoon(SHORT, [VehicleConfig()], 8.0)
  stack = platoon.stacks[0]
  take_tx = stack.panda.take_tx

  def corrupt():
    return [(a, d[:-1] + bytes([d[-1] ^ 0x01]), b) if a == 0x1DF else (a, d, b) for a, d, b in take_tx()]
  stack.panda.take_tx = corrupt
  r = platoon.run()
  car = stack.car
  assert car.ignored_frames > 300 and car.parser.errors["checksum"] == car.ignored_frames
  assert not car.engaged and car.accel_command == 0.0
  assert np.all(r.followers[0]["accel_command"] == 0.0)
  assert r.followers[0]["enabled"][-1]   # the stack thinks it drives; the car heard nothing valid


def test_stock_radar_silenced_over_uds_then_resumes_without_tester_present():
  platoon = Platoon(SHORT, [VehicleConfig()], 3.0)
  stack = platoon.stacks[0]
  platoon.run()
  assert stack.car.radar_silenced and not stack.panda.health().relay_malfunction
  # stop the tester-present: after the session timeout the radar talks, the safety model latches
  platoon2 = Platoon(SHORT, [VehicleConfig()], 6.0)
  s2 = platoon2.stacks[0]
  take_tx = s2.panda.take_tx
  s2.panda.take_tx = lambda: [f for f in take_tx() if not (f[0] == 0x18DAB0F1 and f[1][1] == 0x3E)]
  platoon2.run()
  assert s2.panda.health().relay_malfunction


def test_logs_are_readable_and_complete(tmp_path):
  r = run([VehicleConfig()], duration=5.0, log_root=tmp_path)
  events = list(LogReader(r.log_dirs[0] / "vehicle1"))
  kinds = {}
  for e in events:
    kinds[e.which()] = kinds.get(e.which(), 0) + 1
  assert kinds["carState"] == 500 and kinds["carControl"] == 500 and kinds["can"] == 500
  assert kinds["radarState"] == 100 and kinds["longitudinalPlan"] == 100
  assert kinds["simState"] == 500 and kinds["carParams"] == 1
  assert [e.logMonoTime for e in events] == sorted(e.logMonoTime for e in events)


def test_metrics_on_a_hand_made_trajectory():
  from tools.analysis.string_stability import max_abs_dv, min_time_gap, overshoot
  t = np.arange(0, 10, 0.01)
  v_lead = np.interp(t, [0, 2, 4, 10], [20, 20, 25, 25])
  v = np.interp(t, [0, 3, 5, 6, 8, 10], [20, 20, 26, 25, 24.5, 25])
  assert max_abs_dv(t, v_lead, 2.0) == pytest.approx(5.0)
  assert max_abs_dv(t, v, 2.0) == pytest.approx(6.0)
  peak, under = overshoot(t, v, v_lead, 2.0, 6.0)
  assert peak == pytest.approx(1.0) and under == pytest.approx(0.5)
  gap = np.full_like(t, 30.0)
  assert min_time_gap(gap, v) == pytest.approx(30.0 / 26.0)


def test_recorded_openacc_lead_drives_the_platoon():
  path = shared_data("openacc_zalazone", "short_setting_dynamic_part22.csv")
  lead = RecordedLead.from_csv(path)
  assert 30 < lead.t[-1] < 40 and 0 < lead.v.min()
  r = run([VehicleConfig()], scenario=lead, duration=20.0)
  assert not r.collision
  np.testing.assert_allclose(r.lead_v[::100], [lead.speed(t) for t in r.t[::100]], atol=1e-9)


def test_actuator_lag_and_delay_shape_the_response():
  base = VehicleConfig()
  lagged = replace(base, actuator=ActuatorModel(1.0, lag_s=0.5, delay_s=0.2))
  r0, r1 = run([base], duration=20.0), run([lagged], duration=20.0)
  a0, a1 = r0.followers[0]["a"], r1.followers[0]["a"]
  k0, k1 = int(np.argmax(np.abs(a0) > 0.05)), int(np.argmax(np.abs(a1) > 0.05))
  assert k1 > k0 + 20        # the delayed, lagged car responds later


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["linear", "mpc", "idm"])
def test_stop_and_go(planner):
  from tools.sim.scenarios import StopAndGo
  r = run([VehicleConfig(planner)], scenario=StopAndGo(), duration=70.0)
  f = r.followers[0]
  assert not r.collision
  assert f["v"].min() < 0.2                     # it stopped behind the stopped lead
  assert f["v"][-1] > 10.0 and f["enabled"][-1]  # and pulled away again, still engaged
