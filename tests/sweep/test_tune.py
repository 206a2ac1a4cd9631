"""longpilot tune: the paper's §5 procedure converges to gains that `longpilot sim --param-file` runs string
stable; a search range with no good s is said so (exit 1, no tuned.json); bad input is one line, exit 2."""
import json

import pytest

from tests.sweep import longpilot
from tools.tune.procedure import AStar, TuneSetup


def test_initial_gains_are_the_papers():
  g = TuneSetup().gains(1.0)
  assert g["longitudinalTuning.kpBP"] == [0.0, 40.0]
  assert g["longitudinalTuning.kpV"] == pytest.approx([0.75, 0.25])     # a*(v)/2, a* = 1.0 (1 - v/40) + 0.5
  assert g["longitudinalTuning.kiV"] == pytest.approx([0.075, 0.025])   # k_p / 10
  assert "longitudinalTuning.kf" not in g                               # PI for the linear planner
  mpc = TuneSetup(planner="mpc", preset="kf_x2", a_star=AStar(2.0, 40.0, 1.0)).gains(3.0)
  assert mpc["longitudinalTuning.kpV"] == pytest.approx([4.5, 1.5])
  assert mpc["longitudinalTuning.kf"] == pytest.approx(6.0)             # s k_f(preset)


@pytest.mark.slow
def test_tune_converges_and_sim_runs_the_result_string_stable(tmp_path, capsys):
  out = tmp_path / "tune"
  assert longpilot("tune", "--planner", "linear", "--followers", "2", "--scales", "1,4", "--out", str(out)) == 0
  info = json.loads((out / "tune.json").read_text())
  assert info["converged"] and info["tuned_s"] == 4.0
  first = info["curve"][0]
  assert not first["meets_criteria"] and first["max_amplification"] > 1.0    # the initial gains: string unstable
  tuned = json.loads((out / "tuned.json").read_text())
  assert tuned["longitudinalTuning.kpV"] == pytest.approx([3.0, 1.0])
  assert (out / "amplification_vs_s.png").exists() and (out / "report.html").exists()
  check = tmp_path / "check"
  assert longpilot("sim", "--engine", "batch", "--followers", "2", "--param-file", str(out / "tuned.json"),
             "--out", str(check), "--no-plots", "--no-traces") == 0
  m = json.loads((check / "metrics.json").read_text())
  assert m["string_stable"] is True and all(f["amplification"] <= 1.0 for f in m["followers"])
  # none of a range of small scales is enough: said so, exit 1, no tuned.json, the best named
  bad = tmp_path / "small"
  assert longpilot("tune", "--followers", "1", "--scales", "1,1.5", "--out", str(bad)) == 1
  assert "no s in 1..1.5 (2 values) meets every criterion; best: s = 1.5" in capsys.readouterr().err
  assert not (bad / "tuned.json").exists()
  assert json.loads((bad / "tune.json").read_text())["converged"] is False


BAD = [
  (["--a-star", "1,0,0.5"], "--a-star 1,0,0.5: expected A >= 0, V > 0 and B > 0"),
  (["--a-star", "1,2"], "expected 3 comma-separated numbers"),
  (["--scales", "2,1"], "--scales [2.0, 1.0]: expected increasing distinct numbers"),
  (["--param", "longitudinalTuning.kpV=[1]"], "the procedure sets the gains"),
  (["--param", "noSuch=1"], "unknown CarParams field 'noSuch'"),
  (["--from-drive", "/nonexistent/route"], "--from-drive /nonexistent/route:"),
  (["--from-drive", "/tmp", "--actuator-strength", "0.5"], "drop --actuator-strength"),
  (["--actuator-strength", "0"], "argument --actuator-strength"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[m for _, m in BAD])
def test_bad_tune_options_are_one_line_exit_2(tmp_path, capsys, args, message):
  assert longpilot("tune", *args, "--out", str(tmp_path / "o")) == 2
  err = capsys.readouterr().err
  assert message in err and err.count("\n") == 1 and "Traceback" not in err, err
  assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text,message", [("[1]", "expected a JSON object of CarParams fields"),
                                          ("{", "--param-file"), ('{"noSuch": 1}', "unknown CarParams field")])
def test_sim_param_file_bad_input(tmp_path, capsys, text, message):
  path = tmp_path / "p.json"
  path.write_text(text)
  assert longpilot("sim", "--engine", "batch", "--param-file", str(path), "--out", str(tmp_path / "o")) == 2
  err = capsys.readouterr().err
  assert message in err and err.count("\n") == 1, err


@pytest.mark.slow
def test_from_drive_takes_the_actuator_strength_from_a_recorded_drive(tmp_path):
  from tools.tune.cli import C_BOSCH, fit_from_drive
  drive = tmp_path / "drive"
  assert longpilot("sim", "--followers", "1", "--duration", "60", "--actuator-strength", "0.7", "--no-plots",
             "--no-traces", "--out", str(drive)) == 0
  fit = fit_from_drive(drive / "vehicle1")
  assert fit.c / C_BOSCH == pytest.approx(0.7, rel=0.05)
