"""longpilot freq: the first-harmonic fit, the planner-only and closed-loop models, and the simulated gain of the
paper variant within 5 % of the linearised closed loop at every frequency from 0.02 to 0.2 Hz."""
import json
import math

import numpy as np
import pytest

from tests.sweep import longpilot
from tools.analysis.freq import LinearLoop, first_harmonic, planner_only_gain

PAPER = ["--planner", "linear", "--param", "plannerParams.linearVariant=paper"]



def test_first_harmonic_recovers_gain_and_phase():
  t = np.arange(0, 200, 0.01)
  f = 0.05
  lead = 25 + 1.0 * np.sin(2 * np.pi * f * t)
  follower = 25.3 + 0.8 * np.sin(2 * np.pi * f * t - 0.5) + 0.05 * np.sin(2 * np.pi * 3 * f * t)
  X0, X1 = first_harmonic(t, lead, f, 20.0), first_harmonic(t, follower, f, 20.0)
  assert abs(X1) / abs(X0) == pytest.approx(0.8, abs=1e-6)
  assert np.angle(X1 / X0) == pytest.approx(-0.5, abs=1e-6)


def test_models_limits():
  k, tau = 0.2125, 1.7
  w = np.array([1e-4, 10.0])
  assert planner_only_gain(w / (2 * np.pi), k, tau) == pytest.approx([1.0, abs(1 - k * tau)], rel=1e-3)
  # 0 <= k tau <= 2: the planner alone never amplifies
  assert np.all(planner_only_gain(np.logspace(-3, 1, 50), 0.4, 4.9) <= 1.0)
  assert np.any(planner_only_gain(np.logspace(-3, 1, 50), 0.4, 5.1) > 1.0)
  f = np.logspace(-2, 0, 20)
  stiff = LinearLoop(k, tau, 0.6, 0.137, 1e6)      # an infinitely strong loop is the planner alone
  assert stiff.gain(f) == pytest.approx(planner_only_gain(f, k, tau), rel=1e-3)
  loop = LinearLoop(k, tau, 0.6, 0.137, 1.14)
  assert loop.gain(1e-4) == pytest.approx(1.0, abs=1e-3)     # steady state: the follower matches the lead
  assert loop.gain(0.05) > 1.0 >= planner_only_gain(0.05, k, tau)   # the closed loop amplifies where G_p does not


@pytest.mark.slow
def test_paper_variant_matches_the_linearised_model_within_5_percent(tmp_path):
  out = tmp_path / "freq"
  freqs = [0.02, 0.05, 0.1, 0.2]
  assert longpilot("freq", *PAPER, "--freqs", ",".join(map(str, freqs)), "--out", str(out)) == 0
  r = json.loads((out / "freq.json").read_text())
  assert r["frequencies_hz"] == freqs and len(r["followers"]) == 1 and not r["collision"]
  sim, model = np.array(r["followers"][0]["gain"]), np.array(r["closed_loop_model_gain"])
  err = sim / model - 1
  assert np.all(np.abs(err) < 0.05), dict(zip(freqs, err.round(4)))
  phase_err = np.array(r["followers"][0]["phase_deg"]) - np.array(r["closed_loop_model_phase_deg"])
  assert np.all(np.abs(phase_err) < 3.0), dict(zip(freqs, phase_err.round(2)))
  assert len(r["planner_only_gain"]) == 4 and all(g <= 1.0 for g in r["planner_only_gain"])
  assert sim.max() > 1.0    # the closed loop amplifies near 0.05 Hz although the planner alone does not
  assert (out / "bode.png").exists()
  assert math.isclose(r["model"]["K"], (2.0 / 0.6 + 3.5) / 2 / 3.0)


@pytest.mark.parametrize("args,message", [
  (["--freqs", "0.1,abc"], "expected comma-separated frequencies"),
  (["--freqs", "0,0.1"], "expected distinct frequencies in [0.005, 1] Hz"),
  (["--freqs", "0.1,0.1"], "expected distinct frequencies"),
  (["--param", "noSuch=1"], "unknown CarParams field 'noSuch'"),
  (["--followers", "0"], "argument --followers"),
])
def test_bad_freq_options_are_one_line_exit_2(tmp_path, capsys, args, message):
  assert longpilot("freq", *args, "--out", str(tmp_path / "o")) == 2
  err = capsys.readouterr().err
  assert message in err and err.count("\n") == 1, err
