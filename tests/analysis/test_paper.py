"""`longpilot paper`: verdicts computed from the numbers by the written criteria, paper.json's schema, the
report and figures, bad input, both engines alike. Each experiment's measured direction:
test_paper_directions.py."""
import html
import json
import subprocess

import pytest

from tests.conftest import PYTHON
from tools.analysis import paper
from tools.analysis.paper import EXPERIMENTS, experiment_entry, main, selected, summarize

RUN_KEYS = {"out", "mean_amplification", "max_amplification", "ss_index_max", "overshoot_max_mps",
            "settling_time_max_s", "steady_oscillation_mps"}
SHORT = ["--scenario-param", "t_start=3", "--scenario-param", "hold_s=4", "--scenario-param", "v_high=27"]


def summary(**kw):
  base = {"mean_amplification": 1.0, "max_amplification": 1.0, "ss_index_max": 0.0, "overshoot_max_mps": 0.0,
          "overshoot_peak_max_mps": 0.0, "undershoot_end_max_mps": 0.0, "settling_time_max_s": 10.0,
          "steady_oscillation_mps": 0.01, "p_term_max_mps2": 0.1, "plan_accel_max_s": 3.0, "gas_max_s": 0.0,
          "collision": False, "all_settled": True,
          "string_stable": True, "duration_s": 100.0, "out": "runs/x"}
  return {**base, **kw}


def test_judges_follow_their_written_criteria():
  weak = summary(max_amplification=1.05, p_term_max_mps2=0.4, settling_time_max_s=30.0)
  strong = summary(max_amplification=0.99, p_term_max_mps2=0.2, settling_time_max_s=20.0)
  assert EXPERIMENTS["actuator"].judge({"weak": weak, "strong": strong})[0]
  assert not EXPERIMENTS["actuator"].judge({"weak": weak, "strong": {**strong, "max_amplification": 1.001}})[0]
  unsettled_weak = {**weak, "settling_time_max_s": None}          # not settled counts as the longer settling
  assert EXPERIMENTS["actuator"].judge({"weak": unsettled_weak, "strong": strong})[0]
  assert EXPERIMENTS["p_gain"].judge({"k_p0": summary(mean_amplification=1.02),
                                      "2 k_p0": summary(mean_amplification=1.01)})[0]
  assert not EXPERIMENTS["p_gain"].judge({"k_p0": summary(mean_amplification=1.01),
                                          "2 k_p0": summary(mean_amplification=1.01)})[0]
  pi = summary(overshoot_peak_max_mps=0.2, undershoot_end_max_mps=0.1)
  assert EXPERIMENTS["i_term"].judge({"PI": pi, "P only": summary(overshoot_max_mps=0.049)})[0]
  assert not EXPERIMENTS["i_term"].judge({"PI": pi, "P only": summary(overshoot_max_mps=0.051)})[0]
  assert not EXPERIMENTS["i_term"].judge({"PI": pi, "P only": summary(max_amplification=1.001)})[0]
  ok_f = {"kf=1": summary(mean_amplification=1.1, steady_oscillation_mps=0.05),
          "kf=2": summary(mean_amplification=1.0, steady_oscillation_mps=0.3)}
  assert EXPERIMENTS["f_gain"].judge(ok_f)[0]
  assert not EXPERIMENTS["f_gain"].judge({**ok_f, "kf=2": summary(mean_amplification=1.0,
                                                                  steady_oscillation_mps=0.19)})[0]
  assert EXPERIMENTS["fast_slow"].judge({"fast": summary(max_amplification=1.0),
                                         "slow": summary(max_amplification=1.01)})[0]
  assert not EXPERIMENTS["initial_gains"].judge({"initial": summary(max_amplification=1.2, collision=True)})[0]
  assert EXPERIMENTS["initial_gains"].judge({"initial": summary(max_amplification=1.2)})[0]


def test_entry_reports_both_variants_and_the_causes_found():
  fail = ({"k_p0": summary(mean_amplification=1.0), "2 k_p0": summary(mean_amplification=1.01)})
  win = ({"k_p0": summary(mean_amplification=1.02), "2 k_p0": summary(mean_amplification=1.01)})
  results = {("p_gain", "fork"): (False, "fork numbers", fail), ("p_gain", "paper"): (True, "paper numbers", win)}
  causes = {("p_gain", "fork"): [{"element": "gas limit", "description": "d", "reproduced": True, "measured": "m",
                                  "runs": {}, "status": "run"},
                                 {"element": "overshoot allowance", "description": "d", "reproduced": False,
                                  "measured": "m", "runs": {}, "status": "run"},
                                 {"element": "fork parabola", "description": "d", "reproduced": None,
                                  "measured": "never active", "runs": {}, "status": "inactive"}]}
  e = experiment_entry("p_gain", results, causes)
  assert e["reproduced"] is False and e["verdict_variant"] == "fork"
  assert set(e["runs"]) == {"k_p0/fork", "2 k_p0/fork", "k_p0/paper", "2 k_p0/paper"}
  assert e["variants"]["fork"]["causes"] == ["gas limit"] and e["variants"]["paper"]["reproduced"] is True
  assert "with no gas limit it reproduces" in e["measured"] and "paper (reproduced): paper numbers" in e["measured"]
  assert "v_pid at the plan's a_max: k_p0 3.0 s, 2 k_p0 3.0 s" in e["measured"]
  assert "(never active, so not the cause: fork parabola)" in e["measured"]


def test_side_runs_only_for_elements_that_acted():
  from tools.analysis.paper import active_elements
  exp = EXPERIMENTS["actuator"]
  idle = {"gas_max": 0.0, "fork_parabola": 0.0, "max_runaway": 3.0, "overshoot_allowance": 0.0, "plan_accel_max": 0.0}
  to_run, skipped = active_elements(exp, [summary(limited_s_max=idle), summary(limited_s_max=idle)])
  assert [e.name for e in to_run] == ["fork curve and limits", "maximum runaway speed"]   # no key: always tried
  # (plan acceleration limits has a key: 0 s at the plan's a_max here)
  assert {r["element"] for r in skipped} == {"plan acceleration limits", "fork parabola", "overshoot allowance",
                                             "gas limit"}
  assert all(r["reproduced"] is None and "cannot be the cause" in r["measured"] for r in skipped)
  busy = {**idle, "gas_max": 0.01}
  to_run, _ = active_elements(exp, [summary(limited_s_max=idle), summary(limited_s_max=busy)])
  assert "gas limit" in [e.name for e in to_run]


def test_summary_of_a_run_with_an_unsettled_follower():
  f = {"amplification": 1.1, "ss_index": 0.1, "overshoot_mps": 0.2, "overshoot_peak_mps": 0.2,
       "undershoot_end_mps": 0.1, "settling_time_s": None, "steady_oscillation_mps": 0.3, "p_term_max_mps2": 0.5,
       "index": 2, "limited_s": {"gas_max": 1.0, "plan_accel_max": 4.0}}
  g = {**f, "amplification": 0.9, "settling_time_s": 12.0, "index": 1}
  s = summarize({"followers": [g, f], "collision": False, "all_settled": False, "string_stable": False,
                 "duration_s": 355.0})
  assert s["mean_amplification"] == pytest.approx(1.0) and s["max_amplification"] == 1.1
  assert s["plan_accel_max_s"] == 4.0 and s["gas_max_s"] == 1.0
  assert s["settling_time_max_s"] is None and s["null_reasons"]["settling_time_max_s"] == \
    "followers [2] did not settle within the run"


@pytest.mark.parametrize("args,match", [
  (["zigzag"], "unknown experiment 'zigzag'; choose from actuator, p_gain"),
  (["pgain"], "(did you mean p_gain?)"),
  (["--followers", "0"], "argument --followers: 0 is out of range"),
  (["--jobs", "0"], "argument --jobs: 0 is out of range"),
  (["--jobs", "nan"], "argument --jobs: 'nan' is not an integer"),
  (["--engine", "sumo"], "argument --engine: invalid choice: 'sumo'"),
  (["--scenario-param", "v_low=-3"], "scenario oscillation: v_low=-3 is out of range"),
  (["--engine", "batch", "--logs"], "--logs: the batch engine writes no rlogs; use --engine lockstep"),
])
def test_bad_input_is_one_line(tmp_path, capsys, args, match):
  try:
    code = main(["--out", str(tmp_path / "p"), *args])
  except SystemExit as e:
    code = e.code
  err = capsys.readouterr().err
  assert code == 2 and match in err and err.count("\n") == 1, err
  assert not (tmp_path / "p").exists()


def test_out_must_not_be_a_file_or_a_foreign_folder(tmp_path, capsys):
  (tmp_path / "f").write_text("x")
  assert main(["--out", str(tmp_path / "f")]) == 2
  assert "is a file" in capsys.readouterr().err
  assert selected(["all"]) == list(EXPERIMENTS) and selected(["i_term", "i_term"]) == ["i_term"]


def test_paper_command_writes_the_schema_report_and_figures(tmp_path, py_env):
  out = tmp_path / "paper"
  p = subprocess.run([PYTHON, "-m", "selfdrive.cli", "paper", "p_gain", "--followers", "1", "--jobs", "2",
                      "--no-causes", "--out", str(out), *SHORT], env=py_env, capture_output=True,
                     text=True, timeout=600)
  assert p.returncode == 0, p.stderr
  data = json.loads((out / "paper.json").read_text())
  (e,) = data["experiments"]
  assert {"name", "claim", "runs", "reproduced", "measured", "criterion"} <= set(e)
  assert e["name"] == "p_gain" and set(e["runs"]) == {"k_p0/fork", "2 k_p0/fork", "k_p0/paper", "2 k_p0/paper"}
  for label, run in e["runs"].items():
    assert RUN_KEYS <= set(run), label
    m = json.loads((out / run["out"] / "metrics.json").read_text())
    assert summarize(m)["mean_amplification"] == pytest.approx(run["mean_amplification"])
  # the verdict is the criterion applied to the measured numbers, nothing else
  by = {v: {lab.split("/")[0]: r for lab, r in e["runs"].items() if lab.endswith("/" + v)} for v in ("fork", "paper")}
  assert e["reproduced"] == EXPERIMENTS["p_gain"].judge(by["fork"])[0]
  assert e["variants"]["paper"]["reproduced"] == EXPERIMENTS["p_gain"].judge(by["paper"])[0]
  assert isinstance(e["reproduced"], bool) and "k_p0: mean amplification" in e["measured"]
  for f in e["figures"]:
    assert (out / f).stat().st_size > 5000, f
  assert {f.rsplit("-", 1)[1] for f in e["figures"]} == {"speed.png", "terms.png", "tracking.png", "ss_index.png"}
  page = (out / "report.html").read_text()
  assert html.escape(e["claim"]) in page and html.escape(e["criterion"]) in page and "runs/" in page
  assert (out / ".longpilot-output").exists() and not list(tmp_path.glob(".paper.partial-*"))
  assert not list((out / "runs").rglob("rlog.zst"))          # rlogs only with --logs
  assert "p_gain" in p.stdout and "runs in" in p.stdout


def test_experiments_cover_the_papers_table():
  assert list(EXPERIMENTS) == ["actuator", "p_gain", "i_term", "f_gain", "fast_slow", "initial_gains"]
  assert {e.planner for e in EXPERIMENTS.values()} == {"linear", "mpc"}
  assert paper.VARIANTS == {"linear": ("fork", "paper"), "mpc": ("op10s", "paper")}
  for e in EXPERIMENTS.values():
    assert e.criterion and e.claim and all(s.planner == e.planner for s in e.specs)


def test_batch_engine_takes_every_run():
  """--engine batch: every run (side runs with a sim switch included) batched, at most --jobs batches of
  consecutive runs by code path; --engine lockstep: one run per work item."""
  from pathlib import Path

  from tools.analysis.paper import LINEAR_ELEMENTS, Task, plan_runs, split_work
  plan, _ = plan_runs(["actuator", "p_gain"], 2)
  switch, override = LINEAR_ELEMENTS[0], LINEAR_ELEMENTS[1]
  assert switch.switches and not override.switches
  first = next(iter(plan.tasks.values()))
  side = [plan.add(Task(first.spec, first.variant, 2, (), (e,)), f"side{i}") for i, e in enumerate((switch, override))]
  work = split_work(plan, list(plan.tasks), Path("/r"), 2, "batch", False)
  assert plan.dirs[side[1]] == "actuator-weak-paper"       # "the fork's curve off" is the paper variant's main run
  assert [(e, len(items)) for e, items in work] == [("batch", 4), ("batch", 5)]   # 9 runs, --jobs 2
  variants = [plan.tasks[k].overrides["plannerParams.linearVariant"] for _, items in work for k, *_ in items]
  assert variants == ["fork"] * 5 + ["paper"] * 4          # consecutive slices by code path, the switched run too
  assert sorted(k for _, items in work for k, *_ in items) == sorted(plan.tasks)
  lock = split_work(plan, list(plan.tasks), Path("/r"), 2, "lockstep", False)
  assert len(lock) == len(plan.tasks) and {e for e, _ in lock} == {"lockstep"}


NUMBERS = ("mean_amplification", "max_amplification", "ss_index_max", "overshoot_max_mps", "overshoot_peak_max_mps",
           "undershoot_end_max_mps", "steady_oscillation_mps", "p_term_max_mps2")


@pytest.mark.slow
def test_both_engines_give_the_same_verdicts_causes_and_numbers(tmp_path):
  """A short `actuator` (it fails for the fork here, so side runs are made, one with a sim switch): verdicts,
  causes and every number agree within the
  batch engine's documented tolerance (1e-6 m/s for the linear planner; times to the 10 ms tick)."""
  args = ["actuator", "--followers", "1", "--jobs", "2", *SHORT]
  assert main([*args, "--out", str(tmp_path / "lockstep"), "--engine", "lockstep"]) == 0
  assert main([*args, "--out", str(tmp_path / "batch"), "--engine", "batch"]) == 0
  lock, batch = (json.loads((tmp_path / e / "paper.json").read_text()) for e in ("lockstep", "batch"))
  assert lock["engine"] == "lockstep" and batch["engine"] == "batch"
  (el,), (eb,) = lock["experiments"], batch["experiments"]
  assert eb["reproduced"] == el["reproduced"] and eb["measured"] == el["measured"]
  assert not el["reproduced"] and el["variants"]["fork"]["side_runs"]       # measured here: side runs happened
  for variant, vl in el["variants"].items():
    vb = eb["variants"][variant]
    assert (vb["reproduced"], vb["causes"]) == (vl["reproduced"], vl["causes"])
    assert [(s["element"], s["status"], s["reproduced"]) for s in vb["side_runs"]] == \
      [(s["element"], s["status"], s["reproduced"]) for s in vl["side_runs"]]
    assert all(s["engine"] == "batch" for s in vb["side_runs"] if s["status"] == "run")
  assert [s["element"] for s in eb["variants"]["fork"]["side_runs"] if s["status"] == "run"] == \
    ["plan acceleration limits", "fork curve and limits"]   # measured: the sim switch's side run, then the next
  for label, rl in el["runs"].items():
    rb = eb["runs"][label]
    assert rl["engine"] == "lockstep" and rb["engine"] == "batch"
    for k in NUMBERS:
      assert (rb[k] is None) == (rl[k] is None), (label, k)
      if rl[k] is not None:
        assert rb[k] == pytest.approx(rl[k], abs=1e-6), (label, k)
    for k in ("settling_time_max_s", "duration_s"):
      assert (rb[k] is None) == (rl[k] is None) and (rl[k] is None or abs(rb[k] - rl[k]) <= 0.0101), (label, k)
    assert (rb["collision"], rb["all_settled"]) == (rl["collision"], rl["all_settled"])
  assert not list((tmp_path / "batch" / "runs").rglob("rlog.zst"))
  page = (tmp_path / "batch" / "report.html").read_text()
  assert "<th>engine</th>" in page
