"""Our full stack behind a recorded leader: the batch engine equals the lockstep one row by row, starts where
the real follower was, keeps one leader path with the data, and its calibration finds what the data can tell."""
import numpy as np
import pytest

from selfdrive.car.honda.interface import CarInterface
from tools.realdata.calibrate import FitOptions, calibrate
from tools.realdata.models import LeaderTrace
from tools.realdata.stack import BatchStackEngine, LockstepStackEngine, headway_overrides, window_trace
from tools.realdata.synthetic import lead_profile

DT = 0.1
# the batch engine's documented agreement with the lockstep engine (README "The contract", tests/sim/test_batch.py)
BATCH_TOL_MPS = {"linear": 1e-6, "mpc": 1e-3}


def _trace(n: int, t_shift: float = 5.0) -> LeaderTrace:
  """A leader with a dip, and a 'measured' follower that sits at spacing 25 m and 12 m/s at the start."""
  t = np.arange(n) * DT
  v_lead = lead_profile(t + t_shift)
  x_lead = 25.0 + np.r_[0, np.cumsum(0.5 * (v_lead[1:] + v_lead[:-1]) * DT)]
  return LeaderTrace(t, DT, v_lead, x_lead, np.full(n, 25.0), np.full(n, 12.0))


def test_stack_starts_at_the_measured_state_and_follows_the_leader_path():
  tr = _trace(150)
  eng = LockstepStackEngine()
  s, v = eng.simulate(eng.default_theta[None, :], tr)
  assert s.shape == v.shape == (1, 150)
  assert s[0, 0] == pytest.approx(25.0, abs=0.02) and v[0, 0] == pytest.approx(12.0, abs=0.01)
  # the lockstep gap moves as the recorded leader path and the simulated speed say
  moved = tr.x_lead[-1] - tr.x_lead[0] - np.sum(0.5 * (v[0, 1:] + v[0, :-1]) * DT)
  assert s[0, -1] - s[0, 0] == pytest.approx(moved, abs=0.3)
  assert eng.default_theta.tolist() == [3.0, 1.0]


@pytest.mark.parametrize("planner", ["linear", "mpc"])
def test_batch_engine_equals_lockstep_row_by_row(planner):
  """Three parameter sets (the defaults, a soft and a stiff low level) with the car's fitted headway: one
  batch run against three lockstep runs."""
  tr = _trace(120)
  theta = np.array([[3.0, 1.0], [6.5, 0.4], [1.8, 2.5]])
  ov = headway_overrides(planner, {"k": 0.3, "tau_s": 1.2, "delta_m": 6.0})
  sb, vb = BatchStackEngine(planner, base_overrides=ov).simulate(theta, tr)
  sl, vl = LockstepStackEngine(planner, base_overrides=ov).simulate(theta, tr)
  assert sb.shape == vb.shape == (3, 120)
  tol = BATCH_TOL_MPS[planner]
  for b in range(3):
    assert np.max(np.abs(vb[b] - vl[b])) <= tol, f"row {b}: max |v_batch - v_lockstep|"
    assert np.max(np.abs(sb[b] - sl[b])) <= tol * tr.duration_s, f"row {b}: max |gap_batch - gap_lockstep|"
  assert np.ptp(vb[:, -1]) > 0.01    # the rows did differ


def test_fitted_headway_reaches_the_planner():
  ov = headway_overrides("linear", {"k": 0.2, "tau_s": 0.9, "delta_m": 7.5})
  pp = CarInterface.get_params(planner="linear", overrides=ov).plannerParams
  assert [pp.linearTimeHeadway, pp.jamDistance, *pp.linearKV] == pytest.approx([0.9, 7.5, 0.2, 0.2], abs=1e-6)
  pp = CarInterface.get_params(planner="mpc", overrides=headway_overrides("mpc", {"k": 0.2, "tau_s": 0.9,
                                                                                  "delta_m": 7.5})).plannerParams
  assert [pp.mpcTimeHeadway, pp.jamDistance] == pytest.approx([0.9, 7.5], abs=1e-6)
  assert headway_overrides("linear", None) == {}


def test_window_trace_keeps_leader_and_follower_consistent():
  v_lead, v_f = lead_profile(np.arange(600) * DT), np.full(600, 11.0)
  gap = 20.0 + np.r_[0, np.cumsum(0.5 * ((v_lead - v_f)[1:] + (v_lead - v_f)[:-1]) * DT)]
  tr = LeaderTrace.from_measured(DT, v_lead, v_f, gap, t0_abs=100.0)
  w = window_trace(tr, center_s=140.0, width_s=20.0)
  assert w.t0_abs == pytest.approx(130.0) and len(w.t) == 200
  x_f = np.r_[0, np.cumsum(0.5 * (w.speed[1:] + w.speed[:-1]) * DT)]
  assert w.x_lead - x_f == pytest.approx(w.spacing, abs=1e-6)   # the follower's front bumper is 0 at its start
  assert window_trace(tr, 140.0, 1000.0) is tr


@pytest.mark.parametrize("engine", [LockstepStackEngine, BatchStackEngine])
def test_unknown_planner_is_an_error(engine):
  with pytest.raises(ValueError, match="stack planner 'idm'"):
    engine("idm")


def _synthetic_follower(eng, theta, n: int, seed: int = 1) -> LeaderTrace:
  """Our stack at `theta` behind the _trace leader, measured with noise (0.01 m/s, 0.02 m)."""
  probe = _trace(n)
  s, v = eng.simulate(np.array([theta]), probe)
  rng = np.random.default_rng(seed)
  return LeaderTrace.from_measured(DT, probe.v_lead, v[0] + rng.normal(0, 0.01, n), s[0] + rng.normal(0, 0.02, n))


@pytest.mark.slow
def test_mpc_pif_stack_calibration_recovers_S_and_the_gain_scale():
  """MPC + PIF: the feedforward k_f a_target / S is not scaled by the gain scale, so S and the gains are
  separately identified. A follower made by our stack (S = 4.2, gain x1.3, noisy) behind a dip: the
  multi-start fit on the batch engine recovers both within 5 %. Its sigma is optimistic (the noise of the
  measured path that places the leader is not in it, README): the truth lies 1.8 sigma off here, so the
  check is the one of test_confidence_is_of_the_right_size (a sigma 10x off fails)."""
  eng = BatchStackEngine("mpc")
  fit = calibrate(eng, [_synthetic_follower(eng, [4.2, 1.3], 250)], FitOptions(screen=16, starts=2))
  for name, truth in (("gb_scale", 4.2), ("gain_scale", 1.3)):
    assert fit.params[name] == pytest.approx(truth, rel=0.05), name
    assert abs(fit.params[name] - truth) < 6.0 * fit.std[name], name
  assert fit.tied == [] and fit.at_bound == []
  assert fit.rmse_spacing_m < 0.1 and fit.rmse_speed_mps < 0.05


@pytest.mark.slow
def test_linear_pi_stack_calibration_on_the_batch_engine_finds_its_loop_gain():
  """Linear + PI on the batch engine (multi-start): with no F term only gain_scale / S is identified; the fit
  finds that ratio within 5 % and reports the pair as tied."""
  eng = BatchStackEngine()
  fit = calibrate(eng, [_synthetic_follower(eng, [4.2, 1.3], 200)], FitOptions(screen=8, starts=2))
  assert fit.params["gain_scale"] / fit.params["gb_scale"] == pytest.approx(1.3 / 4.2, rel=0.05)
  assert fit.rmse_spacing_m < 0.1
  assert [t[:2] for t in fit.tied] == [["gb_scale", "gain_scale"]]


@pytest.mark.slow
def test_linear_pi_stack_calibration_on_lockstep_finds_its_loop_gain():
  """The lockstep engine's grid path: a follower made by our own stack (S = 4.2, gain x1.3) behind a
  recorded-style leader. With linear + PI the loop gain is gain_scale / S (no F term): the fit finds that
  ratio and reports S and the gain scale as tied, rather than inventing one of them."""
  eng = LockstepStackEngine()
  probe = _trace(200)
  s, v = eng.simulate(np.array([[4.2, 1.3]]), probe)
  tr = LeaderTrace.from_measured(DT, probe.v_lead, v[0], s[0])
  fit = calibrate(eng, [tr], FitOptions(grid=2, refine_nfev=3))
  assert fit.params["gain_scale"] / fit.params["gb_scale"] == pytest.approx(1.3 / 4.2, rel=0.05)
  assert fit.rmse_spacing_m < 0.1
  assert [t[:2] for t in fit.tied] == [["gb_scale", "gain_scale"]]


@pytest.mark.slow
def test_stack_calibration_on_a_real_follower_with_the_batch_engine():
  """--stack on a shared OpenACC file (skipped when absent): the TOYOTA_RAV4 behind the MAZDA_3 on a 25 s
  window, multi-start on the batch engine; the fitted stack re-run on the lockstep engine is the same car."""
  from tests.conftest import shared_data
  from tools.realdata.analysis import AnalysisOptions, analyse
  path = shared_data("openacc_zalazone", "short_setting_dynamic_part22.csv")
  an = analyse(str(path), AnalysisOptions(models=("linear",), stack=True, drive=False, stack_window_s=25.0,
                                          followers=(3,), fit=FitOptions(screen=8, starts=2)))
  (f,) = an.followers
  st = f.json["calibration"]["stack"]["linear"]
  assert st["engine"] == "batch" and st["runs"] < st["evaluations"]
  assert 1.5 <= st["gb_scale"] <= 8.0 and 0.25 <= st["gain_scale"] <= 4.0
  assert 0 < st["rmse_spacing_m"] < 10 and 0 < st["rmse_speed_mps"] < 3
  fit = f.stack_fits["linear"]
  eng = LockstepStackEngine("linear", base_overrides=headway_overrides("linear", f.json["calibration"]["linear"]))
  s_l, v_l = eng.simulate(np.array([list(fit.params.values())]), f.window)
  s_b, v_b = fit.simulated[0]
  assert np.max(np.abs(v_b - v_l[0])) <= BATCH_TOL_MPS["linear"]
  assert np.max(np.abs(s_b - s_l[0])) <= BATCH_TOL_MPS["linear"] * f.window.duration_s
