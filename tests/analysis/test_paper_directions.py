"""Each experiment of `longpilot paper` on the paper's oscillation, through the command's own functions
(plan_runs -> run_batch_tasks, the worker of `--engine batch` -> verdicts, i.e. the written criteria applied to
the measured numbers), with 3 followers instead of 5: the direction that was MEASURED (README "Reproduce the
paper"). Where a claim reproduces, its direction is asserted numerically; where it does not on the authors'
code, the test asserts what was measured and, where it is cheap, the cause that was found, with a comment.

The oscillation is the default one (the README's table comes from it): a shorter one would be a different
experiment. 3 followers give the same verdicts and directions as the README's 5 (checked when the file was
written; the slow preset's collision at follower 5 is the only thing 3 followers do not show). No side runs:
the one cause found by a side run here ("fork curve and limits" for actuator) is the paper variant's main run.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from tools.analysis.paper import (
  EXPERIMENTS,
  NO_OVERSHOOT_MPS,
  STEADY_OSCILLATION_MPS,
  VARIANTS,
  plan_runs,
  run_batch_tasks,
  verdicts,
)

FOLLOWERS = 3
pytestmark = pytest.mark.slow     # one module fixture: 20 runs on the batch engine, ~40 s CPU


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
  """{(experiment, variant): (reproduced, measured, {label: run summary})} for all six experiments and both
  variants, as `longpilot paper all --engine batch --no-causes --followers 3` computes them (without figures)."""
  root = tmp_path_factory.mktemp("paper-directions")
  names = list(EXPERIMENTS)
  plan, refs = plan_runs(names, FOLLOWERS)
  keys = list(plan.tasks)
  summaries = run_batch_tasks([(plan.tasks[k], str(root / plan.dirs[k]), False) for k in keys])
  done = {k: {"out": str(root / plan.dirs[k]), **s} for k, s in zip(keys, summaries)}
  assert {s["engine"] for s in done.values()} == {"batch"}
  out = verdicts(names, refs, done)
  assert set(out) == {(n, v) for n in names for v in VARIANTS[EXPERIMENTS[n].planner]}
  return out


def followers(run: dict) -> list[dict]:
  return json.loads((Path(run["out"]) / "metrics.json").read_text())["followers"]


def above_leaders_peak(run: dict) -> float:
  """Follower 1's highest v_target minus the leader's (the lead's) highest speed, m/s."""
  tr = np.load(Path(run["out"]) / "trace.npz")
  return float(np.nanmax(tr["v_target1"]) - np.max(tr["lead_v"]))


def test_actuator(results):
  ok, _, r = results[("actuator", "fork")]
  weak, strong = r["weak"], r["strong"]
  # NOT reproduced on the authors' code: the strong actuator amplifies too (README: 1.030)...
  assert not ok and strong["max_amplification"] > 1.0
  # ...while the rest of the claim holds: weak amplifies more, has the larger P term and settles later
  assert weak["max_amplification"] > strong["max_amplification"]
  assert weak["p_term_max_mps2"] > strong["p_term_max_mps2"]
  assert weak["settling_time_max_s"] > strong["settling_time_max_s"]
  # The cause found: the fork's planner curve and acceleration limits. Replaced by the paper's law and 0.8.3's
  # limits (the side run "fork curve and limits" = the paper variant's main run), the claim comes out...
  ok_paper, _, p = results[("actuator", "paper")]
  assert ok_paper and p["weak"]["max_amplification"] > 1.0 >= p["strong"]["max_amplification"]
  # ...and with the fork, v_pid sits on the plan's a_max (below the lead's 0.5 m/s² ramp) far longer
  for label in ("weak", "strong"):
    assert r[label]["plan_accel_max_s"] > p[label]["plan_accel_max_s"] > 0.0, label


@pytest.mark.parametrize("variant", VARIANTS["linear"])
def test_p_gain(results, variant):
  # reproduced with both variants: doubling k_p lowers the mean amplification
  ok, _, r = results[("p_gain", variant)]
  assert ok and r["2 k_p0"]["mean_amplification"] < r["k_p0"]["mean_amplification"]
  assert r["2 k_p0"]["max_amplification"] < r["k_p0"]["max_amplification"]


def test_i_term(results):
  for variant in VARIANTS["linear"]:
    ok, _, r = results[("i_term", variant)]
    p_only, pi = r["P only"], r["PI"]
    # NOT reproduced with either variant: P only overshoots too (README: 0.278 m/s fork, 0.260 m/s paper)
    assert not ok and p_only["overshoot_max_mps"] > NO_OVERSHOOT_MPS, variant
    # The cause found: that overshoot is the planner's, not the controller's. The constant-time-headway law asks
    # for v > v_lead while the gap is above the desired one after the ramp: follower 1's v_target goes above the
    # leader's peak (0.51 m/s fork, 0.14 m/s paper) and P only tracks it; with PI, v_target stays below it.
    assert above_leaders_peak(p_only) > NO_OVERSHOOT_MPS, variant
    assert above_leaders_peak(pi) < 0.0, variant
  _, _, fork = results[("i_term", "fork")]
  # the fork: PI overshoots at the peak and at the end as the paper says; P only amplifies (1.053)
  assert fork["PI"]["overshoot_peak_max_mps"] > NO_OVERSHOOT_MPS < fork["PI"]["undershoot_end_max_mps"]
  assert fork["P only"]["max_amplification"] > 1.0
  # the paper variant: the PI's undershoot at the end is below the criterion's 0.05 m/s as well
  assert results[("i_term", "paper")][2]["PI"]["undershoot_end_max_mps"] < NO_OVERSHOOT_MPS


def test_f_gain(results):
  ok, _, r = results[("f_gain", "op10s")]
  a, b = r["kf=1"], r["kf=2"]
  # k_f = 2 does improve string stability, as the paper says...
  assert b["mean_amplification"] < a["mean_amplification"]
  # ...but NOT reproduced on the authors' code: k_f = 2 leaves no steady-state oscillation (README: 0.105 m/s
  # peak-to-peak over the last 20 s, below k_f = 1's). No cause found among the candidate elements; the gas limit,
  # one of them, never acted, so it cannot be it.
  assert not ok and b["steady_oscillation_mps"] < STEADY_OSCILLATION_MPS
  assert a["gas_max_s"] == 0.0 == b["gas_max_s"]
  # the 2 s grid: both k_f oscillate by metres per second and never settle, so it says nothing about k_f
  ok_p, _, p = results[("f_gain", "paper")]
  assert not ok_p
  for label in ("kf=1", "kf=2"):
    assert p[label]["steady_oscillation_mps"] > 5 * STEADY_OSCILLATION_MPS and not p[label]["all_settled"], label


def test_fast_slow(results):
  ok, _, r = results[("fast_slow", "op10s")]
  fast, slow = r["fast"], r["slow"]
  # NOT reproduced on the authors' code: the fast controller amplifies too (README: 1.163); the controller only
  # sets the margin, in the paper's direction
  assert not ok and fast["max_amplification"] > 1.0
  assert fast["max_amplification"] < slow["max_amplification"]
  # The cause found: the MPC's plan itself amplifies. I_mpc (from v_start, before any low-level controller) is
  # positive for every fast follower, so no low-level controller can bring v_ego's amplification to <= 1.
  fs = followers(fast)
  assert all(ph["signal"] == "v_start" for f in fs for ph in f["phases"])
  assert all(f["ss_index"] > 0.0 for f in fs), [f["ss_index"] for f in fs]
  ok_p, _, p = results[("fast_slow", "paper")]
  assert not ok_p and p["fast"]["max_amplification"] > 1.0 and not p["fast"]["all_settled"]


@pytest.mark.parametrize("variant", VARIANTS["linear"])
def test_initial_gains(results, variant):
  # reproduced with both variants: the initial gains drive (no collision, every follower settles) but amplify
  ok, _, r = results[("initial_gains", variant)]
  s = r["initial"]
  assert ok and not s["collision"] and s["all_settled"] and s["max_amplification"] > 1.0
