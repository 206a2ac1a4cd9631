"""`longpilot realdata openacc`: the issue's realdata.json schema, report and figures; every usage error is exit 2
with one line."""
import json
import subprocess

import numpy as np
import pytest

from tests.conftest import PYTHON, REPO, shared_data
from tools.realdata.cli import main
from tools.realdata.models import LinearAccEngine
from tools.realdata.synthetic import make_platoon, write_openacc

SCHEMA_LINEAR = {"k", "tau_s", "delta_m", "rmse_spacing_m", "rmse_speed_mps"}


@pytest.fixture(scope="module")
def synthetic_file(tmp_path_factory):
  p = make_platoon([LinearAccEngine(), LinearAccEngine()], [np.array([0.3, 1.2, 4.0, 0.5]),
                                                            np.array([0.2, 1.6, 3.0, 1.0])], duration_s=60.0)
  return write_openacc(tmp_path_factory.mktemp("cli") / "synthetic.csv", p)


def test_json_follows_the_issue_schema(synthetic_file, tmp_path, capsys):
  out = tmp_path / "out"
  assert main(["openacc", str(synthetic_file), "--out", str(out), "--no-drive", "--models", "linear,idm",
               "--screen", "16", "--starts", "1", "--quiet"]) == 0   # a schema test: a light multi-start
  j = json.loads((out / "realdata.json").read_text())
  assert j["file"] == str(synthetic_file)
  assert [f["index"] for f in j["followers"]] == [2, 3] and [f["car"] for f in j["followers"]] == ["SYNTH_2", "SYNTH_3"]
  for f in j["followers"]:
    assert {"index", "car", "amplification", "min_time_gap_s", "calibration"} <= set(f)
    assert len(f["amplification"]) == len(j["oscillations"]) >= 2
    assert SCHEMA_LINEAR <= set(f["calibration"]["linear"])
    assert {"a_mps2", "b_mps2", "s0_m", "T_s", "v0_mps", "rmse_spacing_m", "rmse_speed_mps"} <= \
        set(f["calibration"]["idm"])
    assert f["calibration"]["stack"] is None and f["drive"] is None
    assert f["min_time_gap_s"] > 0.5
  assert {p.name for p in out.iterdir()} == {"realdata.json", "report.html", "time_space.png", "speed.png",
                                             "spacing_fit.png", "platoon.csv"}
  head, *rows = (out / "platoon.csv").read_text().splitlines()
  assert head == "t_s,v1_mps,a1_mps2,v2_mps,a2_mps2,s2_m,v3_mps,a3_mps2,s3_m" and len(rows) == 600
  lo, hi = j["followers"][0]["accel_range_mps2"]
  assert -3.0 < lo < -0.3 and 0.3 < hi < 3.0   # the synthetic lead's dips brake and accelerate the cars
  page = (out / "report.html").read_text()
  assert "SYNTH_3" in page and "spacing_fit.png" in page
  printed = capsys.readouterr().out
  assert "amplification per oscillation" in printed and "SYNTH_2" in printed


def test_drive_our_stack_behind_a_real_leader(tmp_path):
  path = shared_data("openacc_zalazone", "short_setting_dynamic_part22.csv")
  out = tmp_path / "out"
  assert main(["openacc", str(path), "--out", str(out), "--followers", "3", "--models", "linear",
               "--stack-window-s", "25", "--quiet"]) == 0
  j = json.loads((out / "realdata.json").read_text())
  (f,) = j["followers"]
  assert f["car"] == "TOYOTA_RAV4" and f["leader"] == "MAZDA_3"
  d = f["drive"]
  assert d["window_s"][1] - d["window_s"][0] == pytest.approx(25.0)
  for label in ("default", "fitted"):
    r = d["linear"][label]
    assert r["rmse_spacing_m"] > 0 and r["rmse_speed_mps"] > 0
    assert len(r["amplification"]) == len(j["oscillations"]) == len(d["real"]["amplification"])
  assert d["linear"]["fitted"]["overrides"]["plannerParams.linearTimeHeadway"] == \
      pytest.approx(f["calibration"]["linear"]["tau_s"])
  assert (out / "drive.png").exists()


def test_several_files_get_a_folder_each(synthetic_file, tmp_path):
  other = tmp_path / "second.csv"
  other.write_bytes(synthetic_file.read_bytes())
  out = tmp_path / "out"
  assert main(["openacc", str(synthetic_file), str(other), "--out", str(out), "--no-drive", "--models", "linear",
               "--followers", "2", "--screen", "8", "--starts", "1", "--quiet"]) == 0
  assert (out / "synthetic" / "realdata.json").exists() and (out / "second" / "report.html").exists()
  assert "second/report.html" in (out / "index.html").read_text()


@pytest.mark.parametrize("args, message", [
  (["--followers", "4"], "--followers 4: the file has vehicles 1..3"),
  (["--window", "0:50"], "--window 0:50 s holds fewer than 3 samples"),
])
def test_bad_options_for_the_file(synthetic_file, tmp_path, capsys, args, message):
  assert main(["openacc", str(synthetic_file), "--out", str(tmp_path), "--quiet", *args]) == 2
  err = capsys.readouterr().err.strip()
  assert message in err and "\n" not in err


@pytest.mark.parametrize("args", [["--models", "gipps"], ["--stack-planners", "idm"], ["--stack-engine", "warp"],
                                  ["--window", "5:1"], ["--jump-mps", "0"], ["--starts", "0"], ["--followers", "x"]])
def test_usage_errors_exit_2(synthetic_file, tmp_path, capsys, args):
  with pytest.raises(SystemExit) as e:
    main(["openacc", str(synthetic_file), "--out", str(tmp_path), *args])
  assert e.value.code == 2
  assert "error:" in capsys.readouterr().err


def test_unreadable_file_through_the_entry_point(tmp_path):
  r = subprocess.run([PYTHON, "-m", "selfdrive.cli", "realdata", "openacc", str(tmp_path / "missing.csv"), "--out",
                      str(tmp_path / "o")], cwd=REPO, capture_output=True, text=True, timeout=120)
  assert r.returncode == 2
  assert r.stderr.strip().splitlines() == [f"longpilot realdata: {tmp_path / 'missing.csv'}: no such file"]
  assert not (tmp_path / "o" / "realdata.json").exists()


def test_no_source_is_a_usage_error(capsys):
  assert main([]) == 2
  assert "choose a SOURCE" in capsys.readouterr().err


def test_a_platoon_without_oscillations(tmp_path):
  """A steady platoon: no oscillation to measure, nothing to identify; the run still completes and says so."""
  from tests.realdata.helpers import platoon_rows, write_csv
  path = write_csv(tmp_path / "steady.csv", platoon_rows(n=300))
  out = tmp_path / "out"
  assert main(["openacc", str(path), "--out", str(out), "--models", "linear", "--stack-window-s", "8",
               "--followers", "2", "--quiet"]) == 0
  j = json.loads((out / "realdata.json").read_text())
  (f,) = j["followers"]
  assert j["oscillations"] == [] and f["amplification"] == [] and f["drive"]["real"]["amplification"] == []
  assert f["min_time_gap_s"] == pytest.approx(1.5)
  assert f["calibration"]["linear"]["rmse_spacing_m"] < 0.5


def test_a_new_run_replaces_the_old_one_whole(synthetic_file, tmp_path):
  """A run without the drive leaves no drive.png of an earlier run; a failed run changes nothing."""
  out = tmp_path / "out"
  out.mkdir()
  (out / "drive.png").write_bytes(b"old")
  (out / "mine.txt").write_text("not ours")
  assert main(["openacc", str(synthetic_file), "--out", str(out), "--no-drive", "--models", "linear",
               "--followers", "2", "--screen", "8", "--starts", "1", "--quiet"]) == 0
  assert not (out / "drive.png").exists() and (out / "mine.txt").read_text() == "not ours"
  before = (out / "realdata.json").read_text()
  assert main(["openacc", str(tmp_path / "missing.csv"), "--out", str(out), "--quiet"]) == 2
  assert (out / "realdata.json").read_text() == before and not list(out.glob(".tmp*"))
