"""longpilot sweep: the definition, identical results on every executor (in-process, local processes, a Dask
LocalCluster, a real `dask scheduler` + two `dask worker` processes on loopback), --resume after a kill, and
bad input as one line with exit status 2."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import REPO
from tests.sweep import longpilot
from tools.sweep.spec import build, vehicle_configs

# 4 configs x 2 followers x 40 s in 2 chunks: small enough for CI, two chunks so executors can reorder them
SMALL = ["--grid", "computeGbScale=2.5,4", "--grid", "kp_scale=1,2", "--followers", "2", "--duration", "40",
         "--metrics", "stream", "--chunk-configs", "2", "--no-progress", "--no-report"]
VENV_BIN = os.path.dirname(sys.executable)


def sweep(out, *args) -> int:
  return longpilot("sweep", *args, "--out", out)


def table(out):
  return pq.read_table(out / "results.parquet").to_pylist()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
  out = tmp_path_factory.mktemp("ref") / "s"
  assert sweep(out, *SMALL, "--workers", "1") == 0
  return table(out)


def test_configs_are_the_grid_product_then_seeded_samples():
  s = build({"grid": {"planner": ["linear", "mpc"], "computeGbScale": [2, 3, 4]},
             "random": {"actuator_lag_s": [0.0, 0.5]}, "samples": 3, "seed": 7})
  configs = s.configs()
  assert len(configs) == 2 * 3 * 3
  assert [c["planner"] for c in configs[:9]] == ["linear"] * 9 and configs[9]["planner"] == "mpc"
  assert [c["computeGbScale"] for c in configs[:9:3]] == [2, 3, 4]
  lags = [c["actuator_lag_s"] for c in configs[:3]]
  assert [c["actuator_lag_s"] for c in configs[3:6]] == lags and all(0.0 <= x <= 0.5 for x in lags)
  alone = [{"actuator_lag_s": x} for x in lags]
  assert build({"random": {"actuator_lag_s": [0.0, 0.5]}, "samples": 3, "seed": 7}).configs() == alone
  assert build({"random": {"actuator_lag_s": [0.0, 0.5]}, "samples": 3, "seed": 8}).configs() != alone


def test_scale_fields_scale_the_presets_tables():
  s = build({"fixed": {"preset": "slow"}, "grid": {"gain_scale": [2.0]}})
  cp = vehicle_configs(s, {"gain_scale": 2.0})[0].car_params()
  assert list(cp.longitudinalTuning.kpV) == pytest.approx([1.2, 0.8, 0.5])     # slow: 0.5 k_p0
  assert list(cp.longitudinalTuning.kiV) == pytest.approx([0.12, 0.08])
  assert cp.longitudinalTuning.kf == pytest.approx(2.0)
  assert cp.computeGbScale == pytest.approx(5.0)
  k = vehicle_configs(build({"grid": {"linear_k": [0.3]}}), {"linear_k": 0.3})[0].car_params()
  assert list(k.plannerParams.linearKV) == pytest.approx([0.3, 0.3])


@pytest.mark.slow
def test_results_and_sweep_json(tmp_path, reference):
  rows = reference
  assert len(rows) == 4 * 2
  assert [(r["config_id"], r["follower"]) for r in rows] == [(c, f) for c in range(4) for f in (1, 2)]
  assert [r["computeGbScale"] for r in rows[::2]] == [2.5, 2.5, 4, 4]
  for key in ("max_abs_dv_mps", "amplification", "min_spacing_m", "min_time_gap_s", "overshoot_peak_mps",
              "undershoot_end_mps", "collision", "diverged"):
    assert key in rows[0]
  # a weaker actuator (larger S) amplifies more, a larger k_p less: the paper's first two experiments
  amp = {(r["computeGbScale"], r["kp_scale"]): r["amplification"] for r in rows if r["follower"] == 2}
  assert amp[(4, 1.0)] > amp[(2.5, 1.0)] and amp[(4, 2.0)] < amp[(4, 1.0)]


@pytest.mark.slow
def test_full_metrics_are_metrics_json_fields(tmp_path):
  out = tmp_path / "full"
  assert sweep(out, "--grid", "v_high=28,30", "--followers", "1", "--duration", "60", "--no-progress") == 0
  rows = table(out)
  assert len(rows) == 2 and [r["v_high"] for r in rows] == [28, 30]
  # a scenario parameter reaches the lead: its speed swing (follower's / amplification) is v_high - v_low
  assert [r["max_abs_dv_mps"] / r["amplification"] for r in rows] == pytest.approx([3.0, 5.0], abs=1e-6)
  for key in ("settling_time_s", "steady_oscillation_mps", "ss_index", "acceleration.index",
              "deceleration.amplification", "p_term_max_mps2", "platoon_string_stable"):
    assert key in rows[0]
  assert (out / "report.html").exists() and (out / "amplification.png").exists()
  info = json.loads((out / "sweep.json").read_text())
  assert info["complete"] and info["definition"]["grid"] == {"v_high": [28, 30]}
  assert info["versions"]["numpy"] and info["wall_s"] > 0


@pytest.mark.slow
def test_local_processes_equal_in_process(tmp_path, reference):
  out = tmp_path / "w2"
  assert sweep(out, *SMALL, "--workers", "2") == 0
  assert table(out) == reference


@pytest.mark.slow
def test_dask_local_cluster_equals_in_process(tmp_path, reference):
  from distributed import LocalCluster
  with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                    host="127.0.0.1") as cluster:
    out = tmp_path / "lc"
    assert sweep(out, *SMALL, "--scheduler", cluster.scheduler_address) == 0
  assert table(out) == reference
  assert json.loads((out / "sweep.json").read_text())["executor"].startswith("dask tcp://127.0.0.1:")


def _start(args, log):
  return subprocess.Popen([os.path.join(VENV_BIN, "dask"), *args], cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                          start_new_session=True,
                          env={**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")})


def _stop(procs) -> None:
  for p in reversed(procs):
    if p.poll() is None:
      p.send_signal(signal.SIGTERM)
  for p in reversed(procs):
    try:
      p.wait(timeout=20)
    except subprocess.TimeoutExpired:
      os.killpg(p.pid, signal.SIGKILL)
      p.wait(timeout=10)


@pytest.mark.slow
def test_dask_scheduler_and_two_worker_processes_equal_in_process(tmp_path, reference):
  from distributed import Client
  sched_file = tmp_path / "scheduler.json"
  log = open(tmp_path / "dask.log", "w")
  procs = [_start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                   "--scheduler-file", str(sched_file)], log)]
  try:
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
      assert procs[0].poll() is None, (tmp_path / "dask.log").read_text()
      time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    for _ in range(2):
      procs.append(_start(["worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                           "--host", "127.0.0.1"], log))
    with Client(address, timeout=30) as c:
      c.wait_for_workers(2, timeout=60)
      assert len(c.scheduler_info()["workers"]) == 2
    out = tmp_path / "cluster"
    assert sweep(out, *SMALL, "--scheduler", address) == 0
    assert table(out) == reference
  finally:
    _stop(procs)
    log.close()
  assert all(p.poll() is not None for p in procs)   # no process left behind


@pytest.mark.slow
def test_resume_after_a_kill_runs_only_the_missing_chunks(tmp_path, reference):
  out = tmp_path / "killed"
  cmd = [sys.executable, "-m", "selfdrive.cli", "sweep", *SMALL, "--chunk-configs", "1", "--workers", "1",
         "--out", str(out)]
  p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
  try:
    deadline = time.monotonic() + 240
    # polled every 2 ms: with the compiled kernel a chunk of this sweep takes a few tens of ms (at 0.1 s the
    # whole sweep could finish between two looks)
    while not list((out / "chunks").glob("chunk-*.parquet")) and time.monotonic() < deadline and p.poll() is None:
      time.sleep(0.002)
    p.kill()
  finally:
    p.wait(timeout=30)
  done = sorted(x.name for x in (out / "chunks").glob("chunk-*.parquet"))
  assert 1 <= len(done) < 4 and not (out / "results.parquet").exists()
  assert sweep(out, *SMALL, "--chunk-configs", "1") == 2            # no --resume: refused, nothing lost
  assert sweep(out, *SMALL, "--chunk-configs", "1", "--workers", "1", "--resume") == 0
  info = json.loads((out / "sweep.json").read_text())
  assert info["chunks_resumed"] == len(done) and info["configs_run"] == 4 - len(done)
  assert table(out) == reference
  # a different definition never mixes with these chunks
  assert sweep(out, *SMALL, "--chunk-configs", "1", "--resume", "--seed", "3") == 2


BAD = [
  (["--grid", "noSuchField=1,2"], "unknown CarParams field 'noSuchField'"),
  (["--grid", "computeGbScale"], "--grid 'computeGbScale': expected NAME=v1,v2"),
  (["--grid", "computeGbScale=-1,2"], "computeGbScale=-1"),
  (["--grid", "planner=linear,warp"], "planner: 'warp'; choose one of"),
  (["--grid", "actuator_lag_s=0,20"], "actuator_lag_s: 20; expected a number in [0, 10]"),
  (["--grid", "v_high=30,99"], "v_high=99 is out of range"),
  (["--grid", "kp_scale=1,1"], "kp_scale: [1, 1] repeats a value"),
  (["--random", "actuator_lag_s=0.5:0.1", "--samples", "3"], "expected [lo, hi] with finite numbers lo < hi"),
  (["--random", "actuator_lag_s=a:b", "--samples", "3"], "expected NAME=LO:HI with numbers"),
  (["--random", "actuator_lag_s=0:0.5"], "need samples >= 1"),
  (["--grid", "computeGbScale=3", "--samples", "4"], "samples: 4 but no random fields"),
  (["--random", "planner=0:1", "--samples", "2"], "planner: not a numeric field"),
  ([], "nothing to sweep"),
  (["--grid", "computeGbScale=3", "--set", "computeGbScale=4"], "given more than once"),
  (["--grid", "computeGbScale=3", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers is for local"),
  (["--grid", "computeGbScale=3", "--scheduler", "127.0.0.1:8786"], "expected a Dask scheduler address"),
  (["--grid", "computeGbScale=3", "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "1"],
   "--scheduler tcp://127.0.0.1:1: cannot connect within 1 s"),
  (["--grid", "computeGbScale=3", "--workers", "0"], "argument --workers: 0 is out of range"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[m for _, m in BAD])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, args, message):
  assert sweep(tmp_path / "o", *args, "--no-progress") == 2
  err = capsys.readouterr().err
  assert message in err and err.count("\n") == 1 and "Traceback" not in err
  assert not (tmp_path / "o").exists()


BAD_FILES = [
  ("s.yaml", "grid: [computeGbScale\n", "not YAML"),
  ("s.json", "{\"grid\": ", "not JSON"),
  ("s.json", "[1, 2]", "expected a mapping with keys"),
  ("s.yaml", "grid: {computeGbScale: [3]}\nfolowers: 3\n", "unknown keys ['folowers']"),
  ("s.yaml", "grid: {computeGbScale: 3}\n", "grid: computeGbScale: expected a non-empty list"),
  ("s.yaml", "grid: {computeGbScale: [3]}\nfollowers: 0\n", "followers: 0; expected an integer in [1, 100]"),
  ("s.yaml", "grid: {computeGbScale: [3]}\nscenario: csv\n", "scenario: 'csv'; choose one of"),
  ("s.yaml", "grid: {computeGbScale: [3]}\nmetrics: all\n", "metrics: 'all'; choose one of full, stream"),
  ("s.yaml", "grid: {longitudinalTuning.kpV: [[1, 2]]}\n", "kpBP/kpV: 3 breakpoints but 2 values"),
  ("s.yaml", "grid: {computeGbScale: [3]}\nduration_s: -4\n", "duration_s: -4; expected a number of seconds"),
]


@pytest.mark.parametrize("name,text,message", BAD_FILES, ids=[m for *_, m in BAD_FILES])
def test_bad_sweep_files_are_one_line_exit_2(tmp_path, capsys, name, text, message):
  path = tmp_path / name
  path.write_text(text)
  assert sweep(tmp_path / "o", str(path)) == 2
  err = capsys.readouterr().err
  assert message in err and f"sweep file {path}" in err and err.count("\n") == 1, err
  assert not (tmp_path / "o").exists()


def test_missing_file_and_output_that_is_a_file(tmp_path, capsys):
  assert sweep(tmp_path / "o", str(tmp_path / "none.yaml")) == 2
  assert "none.yaml: No such file or directory" in capsys.readouterr().err
  (tmp_path / "f").write_text("x")
  assert sweep(tmp_path / "f", "--grid", "computeGbScale=3", "--no-progress") == 2
  assert "--out " + str(tmp_path / "f") + ": is a file" in capsys.readouterr().err
  (tmp_path / "other").mkdir()
  (tmp_path / "other" / "notes.txt").write_text("mine")
  assert sweep(tmp_path / "other", "--grid", "computeGbScale=3", "--no-progress") == 2
  assert "holds other files" in capsys.readouterr().err
  assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_region_outline_follows_the_cells():
  from tools.sweep.report import region_edges
  inside = np.array([[True, False], [True, True]])
  edges = {tuple(sorted(e)) for e in region_edges(inside)}
  assert len(edges) == 8     # an L of three cells: 8 unit edges around it
  assert ((0.5, -0.5), (0.5, 0.5)) in edges and ((-0.5, -0.5), (0.5, -0.5)) in edges
  assert region_edges(np.zeros((2, 2), bool)) == []


def test_preset_maps_build_and_list(capsys):
  from tools.sweep.maps import MAPS
  for name, m in MAPS.items():
    s = build(m.definition(), f"--map {name}")
    assert s.n_configs() >= 36 and len(s.grid) == 2
  assert longpilot("sweep", "--list-maps") == 0
  assert "ktau-ideal" in capsys.readouterr().out
  ideal = build(MAPS["ktau-ideal"].definition())
  cp = vehicle_configs(ideal, {"linear_k": 0.2, "plannerParams.linearTimeHeadway": 1.7})[0].car_params()
  assert list(cp.longitudinalTuning.kiV) == [0.0, 0.0] and cp.longitudinalTuning.kpV[0] == pytest.approx(6.0)
  assert cp.plannerParams.linearVariant == "paper" and cp.plannerParams.linearTimeHeadway == pytest.approx(1.7)


def test_default_chunks_depend_on_the_definition_only():
  s = build({"grid": {"computeGbScale": [2, 3, 4]}, "random": {"actuator_lag_s": [0, 0.5]}, "samples": 100,
             "metrics": "stream"})
  assert s.chunk_size() == 38                       # 300 configs in >= 8 chunks
  assert build({**s.definition(), "metrics": "full"}).chunk_size() == 38   # given: kept
  big = build({"grid": {"computeGbScale": [2, 3]}, "random": {"actuator_lag_s": [0, 0.5]}, "samples": 10_000,
               "metrics": "full"})
  assert big.chunk_size() == 128 // 5               # full metrics: at most 128 vehicles per chunk
