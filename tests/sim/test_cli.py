"""`longpilot sim` on the command line: the main job, until-settled runs, atomic outputs, every bad input."""
import json
import os
import signal
import subprocess
import time

import pytest

from tests.conftest import PYTHON
from tools.sim.cli import main

SHORT = ["--scenario-param", "t_start=3", "--scenario-param", "hold_s=4", "--scenario-param", "v_high=27"]


def strict_json(path):
  def refuse(c):
    raise ValueError(f"{path}: non-strict JSON constant {c}")
  return json.loads(path.read_text(), parse_constant=refuse)


def sim(argv, capsys):
  """(exit status, stderr) of `longpilot sim ARGV`, in this process."""
  try:
    code = main(argv)
  except SystemExit as e:
    code = e.code
  return code, capsys.readouterr().err


def test_cli_main_job(tmp_path, py_env):
  out = tmp_path / "run"
  p = subprocess.run([PYTHON, "-m", "selfdrive.cli", "sim", "--followers", "2", "--duration", "12",
                      "--out", str(out)], env=py_env, capture_output=True, text=True, timeout=300)
  assert p.returncode == 0, p.stderr
  assert "amplification" in p.stdout and "report:" in p.stdout and "not settled" in p.stdout
  m = strict_json(out / "metrics.json")
  assert [f["index"] for f in m["followers"]] == [1, 2]
  f = m["followers"][0]
  for key in ("max_abs_dv_mps", "amplification", "min_spacing_m", "min_time_gap_s", "overshoot_mps", "ss_index",
              "settling_time_s", "steady_oscillation_mps", "phases"):
    assert key in f
  # 12 s end before the disturbance: nothing to settle to yet, so nothing is scored as settled
  assert f["settled"] is False and f["settling_time_s"] is None and "settle" in f["null_reasons"]["settling_time_s"]
  assert m["string_stable"] is None and "had not settled" in m["null_reasons"]["string_stable"]
  assert m["collision"] is False
  for name in ("speed.png", "spacing.png", "control.png", "time_space.png", "report.html", ".longpilot-output"):
    assert (out / name).exists()
  assert (out / "vehicle2" / "vehicle2--0" / "rlog.zst").exists()
  assert json.loads((out / "config.json").read_text())["duration_mode"] == "fixed"


def test_runs_until_every_follower_settled(tmp_path, capsys):
  out = tmp_path / "o"
  assert main(["--followers", "1", "--no-plots", "--out", str(out), *SHORT]) == 0
  m = strict_json(out / "metrics.json")
  cfg = json.loads((out / "config.json").read_text())
  assert cfg["duration_mode"] == "until settled" and m["stopped_early"] == "settled"
  end = m["disturbance_end_s"]
  assert end == pytest.approx(3 + 4 + 4 + 4)
  assert m["duration_s"] < cfg["max_duration_s"] == pytest.approx(end + 120)
  f = m["followers"][0]
  assert f["settled"] and 0 <= f["settling_time_s"] <= m["duration_s"] - end - 10
  assert f["steady_oscillation_mps"] < 0.2                       # its last 20 s are inside the +-0.1 band
  assert m["string_stable"] is not None and [p["phase"] for p in f["phases"]] == ["acceleration", "deceleration"]
  assert "stopped once every follower had settled" in capsys.readouterr().out


def test_sine_has_no_settling_and_says_why(tmp_path):
  out = tmp_path / "s"
  assert main(["--scenario", "sine", "--followers", "1", "--duration", "30", "--no-plots", "--out", str(out)]) == 0
  f = strict_json(out / "metrics.json")["followers"][0]
  assert f["settling_time_s"] is None and "never reaches a constant speed" in f["null_reasons"]["settling_time_s"]
  assert f["steady_oscillation_mps"] is None and f["null_reasons"]["steady_oscillation_mps"]


@pytest.mark.parametrize("args,match", [
  (["--duration", "-5"], "argument --duration: -5.0 is out of range; expected a finite number in (0, 3600] s"),
  (["--duration", "nan"], "argument --duration: nan is out of range"),
  (["--duration", "inf"], "argument --duration: inf is out of range"),
  (["--duration", "0"], "argument --duration: 0.0 is out of range"),
  (["--duration", "1e9"], "argument --duration: 1000000000.0 is out of range"),
  (["--duration", "ten"], "argument --duration: 'ten' is not a number"),
  (["--actuator-strength", "nan"], "argument --actuator-strength: nan is out of range; expected a finite number in (0"),
  (["--actuator-strength", "0"], "argument --actuator-strength: 0.0 is out of range"),
  (["--actuator-delay", "nan"], "argument --actuator-delay: nan is out of range; expected a finite number in [0, 5] s"),
  (["--actuator-delay", "1e9"], "argument --actuator-delay: 1000000000.0 is out of range"),
  (["--actuator-lag", "-1"], "argument --actuator-lag: -1.0 is out of range"),
  (["--radar-dropout", "2"], "argument --radar-dropout: 2.0 is out of range; expected a finite number in [0, 1]"),
  (["--radar-noise-dist", "nan"], "argument --radar-noise-dist: nan is out of range"),
  (["--followers", "1000000"], "argument --followers: 1000000 is out of range; expected an integer in [1, 100]"),
  (["--followers", "0"], "argument --followers: 0 is out of range"),
  (["--followers", "2.5"], "argument --followers: '2.5' is not an integer"),
  (["--seed", "-1"], "argument --seed: -1 is out of range"),
  (["--planner", "pid"], "argument --planner: invalid choice: 'pid'"),
  (["--scenario", "csv"], "--scenario csv needs --lead-csv PATH"),
  (["--lead-csv", "x.csv"], "--lead-csv is only used with --scenario csv"),
  (["--scenario-param", "v_high=nan"], "scenario oscillation: v_high=nan is out of range"),
  (["--scenario-param", "rate=1"], "--scenario-param rate: not a parameter of scenario 'oscillation'"),
  (["--param", "longitudinalTuning.kff=2"], "unknown CarParams field 'kff'"),
  (["--param", "longitudinalTuning.kf=abc"], "CarParams field longitudinalTuning.kf: expected a number, got 'abc'"),
  (["--engine", "sumo"], "argument --engine: invalid choice: 'sumo'"),
])
def test_bad_option_is_one_line_and_exit_2(tmp_path, capsys, args, match):
  code, err = sim(["--out", str(tmp_path / "o"), *args], capsys)
  assert code == 2 and match in err, err
  assert err.count("\n") == 1 and "Traceback" not in err
  assert not (tmp_path / "o").exists()


def test_bad_paths(tmp_path, capsys):
  a_file = tmp_path / "file"
  a_file.write_text("x")
  code, err = sim(["--out", str(a_file)], capsys)
  assert code == 2 and f"--out {a_file}: is a file; expected a directory" in err
  other = tmp_path / "mine"
  other.mkdir()
  (other / "thesis.tex").write_text("precious")
  code, err = sim(["--out", str(other)], capsys)
  assert code == 2 and "holds other files" in err and (other / "thesis.tex").read_text() == "precious"
  code, err = sim(["--scenario", "csv", "--lead-csv", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
  assert code == 2 and "is a directory; expected a CSV file" in err and err.count("\n") == 1


@pytest.mark.parametrize("text,match", [
  ("Time,Speed1\n0,20\nnan,21\n2,22\n", "Time 'nan' is not a finite number"),
  ("Time,Speed1\n0,20\n1,1e9\n", "Speed1 '1e9' is not a plausible speed"),
  ("Time,Speed1\n0,20\n-1,21\n", "is not strictly increasing"),
])
def test_bad_lead_csv_on_the_command_line(tmp_path, capsys, text, match):
  csv = tmp_path / "lead.csv"
  csv.write_text(text)
  code, err = sim(["--scenario", "csv", "--lead-csv", str(csv), "--out", str(tmp_path / "o")], capsys)
  assert code == 2 and match in err and err.count("\n") == 1


@pytest.mark.parametrize("content,match", [
  ('{"planner": "mpc"}', "expected a non-empty JSON list of objects"),
  ("[]", "expected a non-empty JSON list of objects"),
  ("[1, 2]", "expected a non-empty JSON list of objects"),
  ("[{", "--vehicles"),
  ('[{"planer": "mpc"}]', "follower 1: unknown keys ['planer']"),
  ('[{}, {"planner": "pid"}]', "follower 2: planner: 'pid'; choose one of linear, mpc, idm"),
  ('[{"preset": 3}]', "follower 1: preset: 3; choose one of"),
  ('[{"actuator_strength": "strong"}]', "follower 1: actuator_strength: 'strong' is out of range"),
  ('[{"actuator_strength": NaN}]', "follower 1: actuator_strength: nan is out of range"),
  ('[{"actuator_delay": 1e400}]', "follower 1: actuator_delay: inf is out of range"),
  ('[{"actuator_lag": -0.1}]', "follower 1: actuator_lag: -0.1 is out of range"),
  ('[{"params": [1]}]', "follower 1: params: expected an object of CarParams fields"),
  ('[{"params": {"longitudinalTuning.kf": "abc"}}]', "follower 1: CarParams field longitudinalTuning.kf: expected"),
  ('[' + ", ".join(["{}"] * 101) + ']', "101 followers; the lockstep engine runs at most 100"),
])
def test_bad_vehicles_file(tmp_path, capsys, content, match):
  v = tmp_path / "v.json"
  v.write_text(content)
  code, err = sim(["--vehicles", str(v), "--out", str(tmp_path / "o")], capsys)
  assert code == 2 and match in err, err
  assert err.count("\n") == 1
  code, err = sim(["--vehicles", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
  assert code == 2 and "is a directory; expected a JSON file" in err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_failed_run_leaves_the_old_output_untouched(tmp_path, py_env, sig):
  out = tmp_path / "out"
  assert main(["--followers", "1", "--duration", "2", "--no-plots", "--out", str(out)]) == 0
  before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
  # a long run into the same folder, interrupted while it runs
  p = subprocess.Popen([PYTHON, "-m", "selfdrive.cli", "sim", "--followers", "1", "--duration", "600", "--no-plots",
                        "--out", str(out)], env=py_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  deadline = time.monotonic() + 60
  while not any(x.name.startswith(".out.partial-") for x in tmp_path.iterdir()):
    assert p.poll() is None and time.monotonic() < deadline, p.stderr.read() if p.poll() is not None else "no start"
    time.sleep(0.2)
  time.sleep(1.0)   # it is writing logs into the partial folder now
  os.kill(p.pid, sig)
  _, err = p.communicate(timeout=60)
  assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err
  after = {q.relative_to(out): q.read_bytes() for q in out.rglob("*") if q.is_file()}
  assert after == before                                              # the old run, byte for byte
  assert [x.name for x in tmp_path.iterdir()] == ["out"]              # no partial folder left behind


def test_help_lists_every_scenario_parameter(capsys):
  with pytest.raises(SystemExit):
    main(["--help"])
  text = capsys.readouterr().out
  for name in ("v_low=25", "hold_s=15", "frequency_hz=0.05", "amplitude=2", "rate=2", "stand_s=5", "speed_col"):
    assert name in text


def test_until_settled_run_ends_soon_after_a_collision(tmp_path):
  # a car that can hardly brake runs into the lead that stops: the rest of the run would be meaningless
  out = tmp_path / "crash"
  assert main(["--scenario", "stop-and-go", "--followers", "1", "--actuator-strength", "0.05", "--no-plots",
               "--out", str(out)]) == 0
  m = strict_json(out / "metrics.json")
  assert m["collision"] is True and m["string_stable"] is False and m["stopped_early"] == "collision"
  assert m["duration_s"] < 20 + 10 + 10 + 2     # the lead stops at 30 s; the crash comes before; +10 s grace
