"""Calibration: a synthetic platoon of known models (with noise) goes through the whole pipeline (CSV writer,
reader, cleaning, fit) and comes back within 5 %; the confidence it reports covers the truth."""
import numpy as np
import pytest

from tools.realdata.analysis import AnalysisOptions, analyse
from tools.realdata.calibrate import FitOptions, calibrate, effective_samples
from tools.realdata.models import IdmEngine, LeaderTrace, LinearAccEngine
from tools.realdata.synthetic import lead_profile, make_platoon, write_openacc

LINEAR_TRUTH = {"k": 0.25, "tau_s": 1.4, "delta_m": 5.0, "lag_s": 0.6}
IDM_TRUTH = {"a_mps2": 1.2, "b_mps2": 2.0, "s0_m": 3.0, "T_s": 1.2, "v0_mps": 18.0}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
  """Lead -> a linear-ACC car -> an IDM car, 120 s at 10 Hz, noise 0.01 m/s on speeds and 0.02 m on
  spacing (several times the high-frequency noise of the shared OpenACC files, 0.001-0.004 m/s)."""
  p = make_platoon([LinearAccEngine(), IdmEngine()],
                   [np.array(list(LINEAR_TRUTH.values())), np.array(list(IDM_TRUTH.values()))], seed=3)
  path = write_openacc(tmp_path_factory.mktemp("synth") / "synthetic.csv", p, cars=["LEAD", "LINEAR_CAR", "IDM_CAR"])
  return analyse(str(path), AnalysisOptions(drive=False))


@pytest.mark.parametrize("index, model, truth", [(2, "linear", LINEAR_TRUTH), (3, "idm", IDM_TRUTH)])
def test_fit_recovers_known_parameters(synthetic, index, model, truth):
  f = next(f for f in synthetic.json["followers"] if f["index"] == index)
  fit = f["calibration"][model]
  for name, value in truth.items():
    assert fit[name] == pytest.approx(value, rel=0.05), name
  assert fit["rmse_spacing_m"] < 0.1 and fit["rmse_speed_mps"] < 0.05
  assert f["best_model"] == model
  assert fit["at_bound"] == []


@pytest.mark.slow
@pytest.mark.parametrize("engine, truth, seeds", [(LinearAccEngine(), LINEAR_TRUTH, (1, 2, 3)),
                                                  (IdmEngine(), IDM_TRUTH, (5, 6))])
def test_confidence_is_of_the_right_size(engine, truth, seeds):
  """Standardised errors (fit - truth) / sigma over a few noise draws, behind an exact lead. The Jacobian
  covariance counts the follower's residual noise only; the noise of the measured path that places the
  leader (errors in variables) makes it optimistic, by up to ~2x here: what the README says. A covariance
  that were off by 10x, or a fit that missed, fails."""
  z = []
  for seed in seeds:
    p = make_platoon([engine], [np.array(list(truth.values()))], seed=seed)
    p.speed[0] = lead_profile(p.t)
    fit = calibrate(engine, [LeaderTrace.from_measured(0.1, p.speed[0], p.speed[1], p.spacing[0])],
                    FitOptions(starts=2, screen=32))
    z += [(fit.params[n] - v) / fit.std[n] for n, v in truth.items()]
  z = np.abs(z)
  assert np.median(z) < 2.0 and np.max(z) < 6.0, np.round(z, 2)


def test_the_wrong_model_fits_worse(synthetic):
  lin, idm = (next(f for f in synthetic.json["followers"] if f["index"] == i)["calibration"] for i in (2, 3))
  assert idm["linear"]["rmse_spacing_m"] > 2 * idm["idm"]["rmse_spacing_m"]
  assert lin["idm"]["rmse_spacing_m"] > 2 * lin["linear"]["rmse_spacing_m"]


def test_multistart_escapes_a_bad_first_guess():
  """The engine's typical values are far from this car; the screened starts still find it."""
  p = make_platoon([LinearAccEngine()], [np.array([1.2, 0.6, 12.0, 2.5])], noise_speed_mps=0.0, noise_spacing_m=0.0)
  tr = LeaderTrace.from_measured(0.1, p.speed[0], p.speed[1], p.spacing[0])
  fit = calibrate(LinearAccEngine(), [tr], FitOptions(starts=2, screen=32))
  assert list(fit.params.values()) == pytest.approx([1.2, 0.6, 12.0, 2.5], rel=0.02)


def test_effective_samples_of_white_and_correlated_residuals():
  rng = np.random.default_rng(0)
  white = rng.normal(size=4000)
  assert effective_samples(white) == pytest.approx(4000, rel=0.1)
  rho = 0.9
  ar = np.zeros(4000)
  for j in range(1, 4000):
    ar[j] = rho * ar[j - 1] + rng.normal()
  assert effective_samples(ar) == pytest.approx(4000 * (1 - rho) / (1 + rho), rel=0.35)


def test_options_are_checked():
  with pytest.raises(ValueError, match="speed_weight_s"):
    FitOptions(speed_weight_s=-1).validate()
  with pytest.raises(ValueError, match="no good stretch"):
    calibrate(LinearAccEngine(), [])


def _trace_for(engine, truth: dict, seed: int = 1) -> LeaderTrace:
  p = make_platoon([engine], [np.array(list(truth.values()))], duration_s=60.0, seed=seed)
  return LeaderTrace.from_measured(0.1, p.speed[0], p.speed[1], p.spacing[0])


def test_starts_side_by_side_fit_as_one_by_one_in_fewer_runs():
  """The starts' trial points share engine runs (_Batcher); each row's result is its own, so every start ends
  exactly where it ends alone."""
  from tools.realdata.calibrate import _Objective, _refine
  eng = LinearAccEngine()
  tr = _trace_for(eng, LINEAR_TRUTH)
  lo, hi = (np.array([getattr(p, b) for p in eng.params]) for b in ("lower", "upper"))
  starts = [np.array([0.1, 0.5, 10.0, 0.3]), np.array([1.0, 2.5, 2.0, 2.0]), np.array([0.3, 1.5, 4.0, 0.5])]
  together = _Objective(eng, [tr], 1.0, lo, hi, 1e-5)
  res = _refine(together, starts, 100)
  alone = _Objective(eng, [tr], 1.0, lo, hi, 1e-5)
  one_by_one = [_refine(alone, [s], 100)[0] for s in starts]
  for a, b in zip(res, one_by_one):
    assert np.array_equal(a.x, b.x) and a.nfev == b.nfev
  assert together.evaluations == alone.evaluations
  assert together.runs < alone.runs and together.runs >= max(r.nfev for r in res)


class _FailsLater(LinearAccEngine):
  """An engine that breaks after a few runs: the error must reach the caller, not die in a refinement thread."""
  calls = 0

  def simulate(self, theta, trace):
    _FailsLater.calls += 1
    if _FailsLater.calls > 3:
      raise RuntimeError("engine broke")
    return super().simulate(theta, trace)


def test_an_engine_error_during_the_refinements_is_raised():
  tr = _trace_for(LinearAccEngine(), LINEAR_TRUTH)
  with pytest.raises(RuntimeError, match="engine broke"):
    calibrate(_FailsLater(), [tr], FitOptions(screen=8, starts=3))
