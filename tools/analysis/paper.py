"""`longpilot paper`: the paper's six experiments (REFERENCE §3), each claim checked against the numbers.

    longpilot paper [EXPERIMENT ...|all] --out DIR [--followers N] [--jobs N] [--engine lockstep|batch]

Every variant is a platoon run through the lockstep simulator (every daemon's step class, the full CAN
path, rlogs), the runs in parallel processes; with --engine batch through the batch engine (tools/sim/batch:
the same numeric code on arrays, equal to lockstep within 1e-6 m/s for the linear planner and 1e-3 m/s for
the MPC; no rlogs), many runs per batch-engine call, each cut where lockstep's stop test would have stopped
it, side runs with sim switches included (paper.json records the engine of every run). Each experiment runs
with both linear-planner variants (plannerParams.linearVariant = fork, the authors' code as they ran it, and
paper, the pure linear law of the paper's equations) where it uses the linear planner, and with both MPC
grids (plannerParams.mpcGrid = op10s, the authors' 10 s grid, and paper, the 2 s grid of the paper's text)
where it uses the MPC.

A claim is `reproduced` when the measured numbers meet the criterion written beside it (CRITERIA; in
paper.json and the report), computed, never set by hand; the top-level verdict is the one with the
authors' code (fork / op10s), every variant's verdict is listed too. Where a claim does not reproduce,
`longpilot paper` switches candidate elements off one at a time in side runs (ELEMENTS: a limit, the
CAN quantization, the 50 Hz command rate, ...) and names those whose removal makes the claim come out,
in `measured`, `causes` and the report. No scenario, gain or tolerance is tuned to a result: the
settings below were fixed from the paper before any run.

Writes DIR (atomically) with paper.json, report.html, figures/ (per experiment and variant: speed of
every vehicle for A and B, follower 1's P, I and F terms, its v_ego vs v_pid vs v_target, the SS index
and the amplification per follower) and runs/<run>/ (each a `longpilot sim` output folder with
metrics.json, config.json, figures, report.html and trace.npz; rlogs with --logs; side runs: numbers only).
"""
from __future__ import annotations

import argparse
import difflib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

VARIANT_FIELD = {"linear": "plannerParams.linearVariant", "mpc": "plannerParams.mpcGrid"}
VARIANTS = {"linear": ("fork", "paper"), "mpc": ("op10s", "paper")}
AUTHORS_VARIANT = {"linear": "fork", "mpc": "op10s"}
NO_OVERSHOOT_MPS = 0.05          # "no overshoot": below one radar speed quantum (1% of the 5 m/s disturbance)
STEADY_OSCILLATION_MPS = 0.2     # a peak-to-peak this large cannot settle into the +-0.1 m/s band
WEAK_STRENGTH = 3.0 / 4.8        # openpilot's stock Bosch S = 4.8 on a car whose gb2accel c is 3
STRONG_STRENGTH = 4.8 / 3.0      # the reciprocal mismatch
TRACE_KEYS = ("v", "v_target", "v_pid", "v_start", "p", "i", "f", "control")
TRACE_STEP = 5                   # trace.npz keeps every 5th 10 ms sample (20 Hz), enough for figures


@dataclass(frozen=True)
class RunSpec:
  """One side of an experiment (A or B): the followers' stack and car."""
  label: str
  planner: str
  preset: str = "default"
  overrides: tuple[tuple[str, object], ...] = ()
  actuator_strength: float = 1.0

  def describe(self) -> str:
    parts = [self.planner, f"preset {self.preset}"] + [f"{k}={v}" for k, v in self.overrides]
    if self.actuator_strength != 1.0:
      parts.append(f"actuator strength {self.actuator_strength:.3g}")
    return ", ".join(parts)


@dataclass(frozen=True)
class Element:
  """Something of the system a side run switches off to see whether it causes a claim's failure.
  `active_key`: the metrics' limited_s entry that says whether it acted at all; an element that never
  acted in the experiment's runs cannot cause its result and gets no side run."""
  name: str
  description: str
  overrides: tuple[tuple[str, object], ...] = ()
  active_key: str | None = None
  switches: tuple[str, ...] = ()   # tools/sim/switches.py


@dataclass
class Experiment:
  name: str
  claim: str
  criterion: str
  specs: tuple[RunSpec, ...]
  judge: Callable[[dict[str, dict]], tuple[bool, str]]
  elements: tuple[Element, ...] = ()

  @property
  def planner(self) -> str:
    return self.specs[0].planner


def _f(x, fmt: str = ".3f") -> str:
  return "n/a" if x is None else format(x, fmt)


def _settle(s: dict) -> float:
  """A run's longest settling time, +inf when some follower did not settle (it is longer than any)."""
  return float("inf") if s["settling_time_max_s"] is None else s["settling_time_max_s"]


def judge_actuator(r: dict[str, dict]) -> tuple[bool, str]:
  w, s = r["weak"], r["strong"]
  ok = (w["max_amplification"] > 1.0 >= s["max_amplification"] and w["p_term_max_mps2"] > s["p_term_max_mps2"]
        and _settle(w) > _settle(s))
  return ok, (f"weak: max amplification {_f(w['max_amplification'])}, |P| up to {_f(w['p_term_max_mps2'], '.2f')} "
              f"m/s², settles in {_f(w['settling_time_max_s'], '.1f')} s; strong: {_f(s['max_amplification'])}, "
              f"{_f(s['p_term_max_mps2'], '.2f')} m/s², {_f(s['settling_time_max_s'], '.1f')} s")


def judge_better(a_label: str, b_label: str) -> Callable[[dict[str, dict]], tuple[bool, str]]:
  def judge(r: dict[str, dict]) -> tuple[bool, str]:
    a, b = r[a_label], r[b_label]
    return b["mean_amplification"] < a["mean_amplification"], (
      f"{a_label}: mean amplification {_f(a['mean_amplification'])} (max {_f(a['max_amplification'])}, SS index "
      f"max {_f(a['ss_index_max'], '+.3f')}); {b_label}: {_f(b['mean_amplification'])} "
      f"(max {_f(b['max_amplification'])}, {_f(b['ss_index_max'], '+.3f')})")
  return judge


def judge_i_term(r: dict[str, dict]) -> tuple[bool, str]:
  pi, p = r["PI"], r["P only"]
  ok = (p["overshoot_max_mps"] < NO_OVERSHOOT_MPS and p["max_amplification"] <= 1.0
        and pi["overshoot_peak_max_mps"] > NO_OVERSHOOT_MPS and pi["undershoot_end_max_mps"] > NO_OVERSHOOT_MPS)
  return ok, (f"P only: overshoot {_f(p['overshoot_max_mps'])} m/s, max amplification {_f(p['max_amplification'])}; "
              f"PI: overshoot at the peak {_f(pi['overshoot_peak_max_mps'])} m/s and at the end "
              f"{_f(pi['undershoot_end_max_mps'])} m/s, max amplification {_f(pi['max_amplification'])}")


def judge_f_gain(r: dict[str, dict]) -> tuple[bool, str]:
  a, b = r["kf=1"], r["kf=2"]
  ok = (b["mean_amplification"] < a["mean_amplification"] and b["steady_oscillation_mps"] is not None
        and b["steady_oscillation_mps"] >= STEADY_OSCILLATION_MPS
        and b["steady_oscillation_mps"] > (a["steady_oscillation_mps"] or 0.0))
  return ok, (f"kf=1: mean amplification {_f(a['mean_amplification'])}, steady-state peak-to-peak "
              f"{_f(a['steady_oscillation_mps'])} m/s; kf=2: {_f(b['mean_amplification'])}, "
              f"{_f(b['steady_oscillation_mps'])} m/s")


def judge_fast_slow(r: dict[str, dict]) -> tuple[bool, str]:
  fast, slow = r["fast"], r["slow"]
  ok = fast["max_amplification"] <= 1.0 < slow["max_amplification"]
  return ok, (f"fast: max amplification {_f(fast['max_amplification'])} (mean {_f(fast['mean_amplification'])}); "
              f"slow: {_f(slow['max_amplification'])} (mean {_f(slow['mean_amplification'])})")


def judge_initial(r: dict[str, dict]) -> tuple[bool, str]:
  s = r["initial"]
  feasible = not s["collision"] and s["all_settled"]
  ok = feasible and s["max_amplification"] > 1.0
  return ok, (f"{'no collision' if not s['collision'] else 'COLLISION'}, "
              f"{'every follower settled' if s['all_settled'] else 'not every follower settled'}, "
              f"max amplification {_f(s['max_amplification'])} (SS index max {_f(s['ss_index_max'], '+.3f')})")


GAS_LIMIT = Element("gas limit", "the controller's gas ceiling (CarParams gasMaxV: 0.6 for the linear branch, "
                    "0.36..0.16 over speed for the MPC branch) lifted to 1.0",
                    (("gasMaxBP", [0.0]), ("gasMaxV", [1.0])), "gas_max")
LINEAR_ELEMENTS = (
  Element("plan acceleration limits", "sim switch no-plan-accel-limits: the plan's a_min / a_max (the fork's "
          "calc_acc_accel_limits with its coasting rule; 0.8.3's tables for the paper law) widened to the Bosch range "
          "[-3.5, 2.0] m/s², so Algorithm 1 moves v_pid as fast as v_target asks", active_key="plan_accel_max",
          switches=("no-plan-accel-limits",)),
  Element("fork curve and limits", "plannerParams.linearVariant=paper: the paper's linear law and openpilot 0.8.3's "
          "acceleration limits instead of the fork's four-portion curve and calc_acc_accel_limits",
          (("plannerParams.linearVariant", "paper"),)),
  Element("fork parabola", "plannerParams.linearPV=[100, 100]: the fork's line continues far from the lead "
          "(its parabola begins beyond 2.5 km)", (("plannerParams.linearPV", [100.0, 100.0]),), "fork_parabola"),
  Element("maximum runaway speed", "plannerParams.maxRunawaySpeed=100 m/s instead of 2: no -2 m/s floor on the "
          "planned relative speed (in the fork also a steeper close-range line runaway / s_des * e)",
          (("plannerParams.maxRunawaySpeed", 100.0),), "max_runaway"),
  Element("overshoot allowance", "Algorithm 1's overshoot allowance 100 m/s instead of 2",
          (("longitudinalTuning.overshootAllowance", 100.0),), "overshoot_allowance"),
  GAS_LIMIT,
)
# (The real-time iteration is not among them: converged solves change max |dv| by <= 0.008 m/s on this
# oscillation, tests/controls/test_mpc.py.)
MPC_ELEMENTS = (
  GAS_LIMIT,
  Element("10 s grid", "plannerParams.mpcGrid=paper: the paper text's 2 s horizon",
          (("plannerParams.mpcGrid", "paper"),)),
  Element("MPC comfort costs", "plannerParams.wAccel 10 -> 1 and wJerk 20 -> 2: a plan that is not held back by "
          "its acceleration and jerk costs", (("plannerParams.wAccel", 1.0), ("plannerParams.wJerk", 2.0))),
)

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
  Experiment("actuator", "a strong actuator damps, a weak one amplifies; the weak one has the larger P term and "
             "settles later",
             "weak: max amplification > 1; strong: max amplification <= 1; weak's largest |P| > strong's; weak's "
             "longest settling time > strong's (not settled counts as longer)",
             (RunSpec("weak", "linear", actuator_strength=WEAK_STRENGTH),
              RunSpec("strong", "linear", actuator_strength=STRONG_STRENGTH)), judge_actuator, LINEAR_ELEMENTS),
  Experiment("p_gain", "doubling k_p improves string stability",
             "2 k_p0's mean amplification over the followers < k_p0's",
             (RunSpec("k_p0", "linear"),
              RunSpec("2 k_p0", "linear", preset="kp_x2")),
             judge_better("k_p0", "2 k_p0"), LINEAR_ELEMENTS),
  Experiment("i_term", "P only: no overshoot, string stable; PI: overshoot at the peak and at the end",
             f"P only: overshoot < {NO_OVERSHOOT_MPS} m/s and max amplification <= 1; PI: overshoot above the peak "
             f"and undershoot at the end both > {NO_OVERSHOOT_MPS} m/s",
             (RunSpec("PI", "linear"), RunSpec("P only", "linear", preset="p_only")), judge_i_term, LINEAR_ELEMENTS),
  Experiment("f_gain", "k_f = 2 improves string stability over k_f = 1, but leaves a steady-state oscillation",
             f"kf=2's mean amplification < kf=1's; kf=2's steady-state peak-to-peak >= {STEADY_OSCILLATION_MPS} m/s "
             "and > kf=1's",
             (RunSpec("kf=1", "mpc"), RunSpec("kf=2", "mpc", preset="kf_x2")),
             judge_f_gain, MPC_ELEMENTS),
  Experiment("fast_slow", "the fast low-level controller damps, the slow one amplifies",
             "fast: max amplification <= 1; slow: max amplification > 1",
             (RunSpec("fast", "mpc", preset="fast"), RunSpec("slow", "mpc", preset="slow")), judge_fast_slow,
             MPC_ELEMENTS),
  Experiment("initial_gains", "the initial gains (k_p = a*(v)/2, k_i = k_p/10) drive the car but are string unstable",
             "no collision, every follower settles, and max amplification > 1",
             (RunSpec("initial", "linear", preset="initial"),), judge_initial, LINEAR_ELEMENTS),
)}


@dataclass(frozen=True)
class Task:
  """One platoon run: a RunSpec with a variant (and elements switched off) for N followers."""
  spec: RunSpec
  variant: str
  followers: int
  scenario_params: tuple[tuple[str, float], ...] = ()
  elements: tuple[Element, ...] = ()

  @property
  def overrides(self) -> dict:
    out = {VARIANT_FIELD[self.spec.planner]: self.variant, **dict(self.spec.overrides)}
    for e in self.elements:
      out.update(dict(e.overrides))
    return out

  @property
  def switches(self) -> tuple[str, ...]:
    return tuple(sorted({s for e in self.elements for s in e.switches}))

  def key(self) -> tuple:
    return (self.spec.planner, self.spec.preset, repr(sorted(self.overrides.items())), self.spec.actuator_strength,
            self.followers, self.scenario_params, self.switches)


@dataclass
class Plan:
  """Tasks by key, with the folder name of each (the first experiment that asks for it names it)."""
  tasks: dict[tuple, Task] = field(default_factory=dict)
  dirs: dict[tuple, str] = field(default_factory=dict)

  def add(self, task: Task, name: str) -> tuple:
    k = task.key()
    if k not in self.tasks:
      self.tasks[k] = task
      self.dirs[k] = name
    return k


def slug(*parts: str) -> str:
  return "-".join("".join(c if c.isalnum() else "_" for c in p).strip("_") for p in parts if p)


def _setup(task: Task) -> tuple:
  """(scenario, follower configs, the longest the run may last) of a task."""
  from tools.sim.cli import SETTLE_TIMEOUT_S
  from tools.sim.lockstep import VehicleConfig
  from tools.sim.scenarios import make_scenario
  from tools.sim.simulated_civic import ActuatorModel
  scenario = make_scenario("oscillation", **dict(task.scenario_params))
  cfg = VehicleConfig(task.spec.planner, task.spec.preset, task.overrides, ActuatorModel(task.spec.actuator_strength),
                      switches=task.switches)
  return scenario, [replace(cfg, actuator=replace(cfg.actuator)) for _ in range(task.followers)], \
    scenario.disturbance_end + SETTLE_TIMEOUT_S


def _record(out_dir: Path, metrics: dict, result, engine: str, wall_s: float, cpu_s: float) -> dict:
  """trace.npz beside the run's outputs; returns its summary (paper.json's run entry)."""
  np.savez_compressed(out_dir / "trace.npz", t=result.t[::TRACE_STEP], lead_v=result.lead_v[::TRACE_STEP],
                      **{f"{k}{i}": f[k][::TRACE_STEP].astype(np.float32)
                         for i, f in enumerate(result.followers, start=1) for k in TRACE_KEYS})
  return {**summarize(metrics), "engine": engine, "wall_s": round(wall_s, 1), "cpu_s": round(cpu_s, 1)}


def run_task(task: Task, out: str, logs: bool, plots: bool = True) -> dict:
  """Worker: one platoon run on the lockstep engine into `out`; returns its summary."""
  from tools.sim.cli import simulate
  out_dir = Path(out)
  out_dir.mkdir(parents=True)
  scenario, configs, duration = _setup(task)
  t0, cpu0 = time.monotonic(), time.process_time()
  metrics, _, result = simulate("oscillation", scenario, configs, out_dir, duration, True, engine="lockstep",
                                plots=plots, logs=logs)
  return _record(out_dir, metrics, result, "lockstep", time.monotonic() - t0, time.process_time() - cpu0)


def run_batch_tasks(items: list[tuple[Task, str, bool]]) -> list[dict]:
  """Worker: platoon runs (task, out, plots) behind one scenario as ONE batch-engine call in this process (its
  cost is mostly per tick, not per vehicle, so the runs share it), each cut where the lockstep engine's stop
  test would have stopped it and written like a lockstep run (no rlogs). A run's wall_s / cpu_s: its even share
  of the batch call plus its own outputs. Returns the summaries in the order of `items`."""
  from tools.sim.cli import run_batch_platoons, write_run
  setups = [_setup(task) for task, _, _ in items]
  scenario, _, duration = setups[0]
  if any(s[2] != duration or s[0] != scenario for s in setups):
    raise ValueError("run_batch_tasks: the runs of one batch must share their scenario")
  t0, cpu0 = time.monotonic(), time.process_time()
  results = run_batch_platoons(scenario, [configs for _, configs, _ in setups], duration, True)
  share_wall, share_cpu = (time.monotonic() - t0) / len(items), (time.process_time() - cpu0) / len(items)
  out = []
  for (_, rel, plots), (_, configs, _), result in zip(items, setups, results):
    t1, cpu1 = time.monotonic(), time.process_time()
    out_dir = Path(rel)
    out_dir.mkdir(parents=True)
    metrics, _ = write_run("oscillation", scenario, configs, out_dir, result, duration, True, share_wall,
                           engine="batch", plots=plots)
    out.append(_record(out_dir, metrics, result, "batch", share_wall + time.monotonic() - t1,
                       share_cpu + time.process_time() - cpu1))
  return out


def summarize(metrics: dict) -> dict:
  """paper.json's numbers for one run, from its metrics.json."""
  fs = metrics["followers"]

  def values(key):
    return [f[key] for f in fs if f[key] is not None]

  def biggest(key):
    v = values(key)
    return max(v) if v else None

  def limit(key):
    v = [f["limited_s"][key] for f in fs if f["limited_s"].get(key) is not None]
    return max(v) if v else None

  amps = values("amplification")
  settle = values("settling_time_s")
  out = {"mean_amplification": float(np.mean(amps)) if amps else None, "max_amplification": biggest("amplification"),
         "ss_index_max": biggest("ss_index"), "overshoot_max_mps": biggest("overshoot_mps"),
         "overshoot_peak_max_mps": biggest("overshoot_peak_mps"),
         "undershoot_end_max_mps": biggest("undershoot_end_mps"),
         "settling_time_max_s": max(settle) if len(settle) == len(fs) else None,
         "steady_oscillation_mps": biggest("steady_oscillation_mps"), "p_term_max_mps2": biggest("p_term_max_mps2"),
         "plan_accel_max_s": limit("plan_accel_max"), "gas_max_s": limit("gas_max"),
         "limited_s_max": {k: limit(k) for k in fs[0]["limited_s"] if k != "null_reasons"} if fs else {},
         "collision": metrics["collision"], "all_settled": metrics["all_settled"],
         "string_stable": metrics["string_stable"], "duration_s": metrics["duration_s"]}
  if out["settling_time_max_s"] is None:
    unsettled = [f["index"] for f in fs if f["settling_time_s"] is None]
    out["null_reasons"] = {"settling_time_max_s": f"followers {unsettled} did not settle within the run"}
  return out


def plan_runs(names: list[str], followers: int, scenario_params: tuple = ()) -> tuple[Plan, dict]:
  """The main runs: {(experiment, variant): {label: task key}}."""
  plan, refs = Plan(), {}
  for name in names:
    exp = EXPERIMENTS[name]
    for variant in VARIANTS[exp.planner]:
      refs[(name, variant)] = {s.label: plan.add(Task(s, variant, followers, scenario_params),
                                                 slug(name, s.label, variant)) for s in exp.specs}
  return plan, refs


def _run_work(work: tuple) -> list[tuple]:
  """Worker: ("lockstep", [(key, task, out, logs)]) or ("batch", [(key, task, out, logs), ...]) ->
  [(key, summary)]. Side runs write numbers and trace.npz only (no figures)."""
  engine, items = work
  if engine == "lockstep":
    ((key, task, out, logs),) = items
    return [(key, run_task(task, out, logs, plots=not task.elements))]
  summaries = run_batch_tasks([(task, out, not task.elements) for _, task, out, _ in items])
  return [(key, s) for (key, _, _, _), s in zip(items, summaries)]


def code_path(task: Task) -> tuple:
  """What makes the batch engine's code path for a run: its planner and variant (the preset: same path)."""
  return task.spec.planner, task.overrides[VARIANT_FIELD[task.spec.planner]], task.spec.preset


def split_work(plan: Plan, todo: list, root: Path, jobs: int, engine: str, logs: bool) -> list[tuple]:
  """The work items for the worker processes: one per lockstep run (the long ones, first) and the batch-engine
  runs in at most `jobs` batches per scenario."""
  def item(k):
    return (k, plan.tasks[k], str(root / "runs" / plan.dirs[k]), logs)
  if engine == "lockstep":
    return [("lockstep", [item(k)]) for k in todo]
  work: list[tuple] = []
  by_scenario: dict[tuple, list] = {}
  for k in todo:
    by_scenario.setdefault(plan.tasks[k].scenario_params, []).append(k)
  for keys in by_scenario.values():
    # a batch's tick costs per code path (planner and variant), hardly per vehicle: consecutive slices of the
    # runs sorted by code path keep the paths of a batch few
    keys.sort(key=lambda k: code_path(plan.tasks[k]))
    n = min(jobs, len(keys))
    bounds = [round(i * len(keys) / n) for i in range(n + 1)]
    work += [("batch", [item(k) for k in keys[a:b]]) for a, b in zip(bounds, bounds[1:])]
  return work


def execute(plan: Plan, root: Path, jobs: int, engine: str, logs: bool, done: dict, log=print) -> None:
  """Run every task of `plan` not in `done` (key -> summary), `jobs` work items at a time in worker processes,
  into root/runs/<dir>: on the lockstep engine one run per item, on the batch engine many runs per
  item. A failed or interrupted run stops the rest (their workers are terminated)."""
  todo = [k for k in plan.tasks if k not in done]
  if not todo:
    return
  n0 = len(done)
  work = split_work(plan, todo, root, jobs, engine, logs)
  pool = get_context("spawn").Pool(max(1, min(jobs, len(work))))
  try:
    for finished in pool.imap_unordered(_run_work, work):
      for k, summary in finished:
        done[k] = s = {"out": f"runs/{plan.dirs[k]}", **summary}
        log(f"[{len(done) - n0}/{len(todo)}] {plan.dirs[k]} ({s['engine']}): {s['duration_s']:.0f} s driven in "
            f"{s['wall_s']:.0f} s, max amplification {_f(s['max_amplification'])}")
    pool.close()
  except BaseException:
    pool.terminate()
    raise
  finally:
    pool.join()


def verdicts(names: list[str], refs: dict, done: dict) -> dict:
  """{(experiment, variant): (reproduced, measured, runs by label)}."""
  out = {}
  for (name, variant), labels in refs.items():
    runs = {label: done[k] for label, k in labels.items()}
    ok, measured = EXPERIMENTS[name].judge(runs)
    out[(name, variant)] = (bool(ok), measured, runs)
  return out


def active_elements(exp: Experiment, main: list[dict]) -> tuple[list[Element], list[dict]]:
  """(elements worth a side run, records for those that never acted in the experiment's main runs)."""
  to_run, skipped = [], []
  for e in exp.elements:
    if e.active_key is None or any((m["limited_s_max"].get(e.active_key) or 0.0) > 0 for m in main):
      to_run.append(e)
    else:
      skipped.append({"element": e.name, "description": e.description, "status": "inactive", "reproduced": None,
                      "runs": {},
                      "measured": f"never active in the main runs (0 s of {e.active_key}): it cannot be the cause, "
                                  "no side run"})
  return to_run, skipped


def find_causes(failing: list[tuple[str, str]], followers: int, scenario_params: tuple, root: Path, jobs: int,
                engine: str, logs: bool, done: dict, log=print) -> dict:
  """Side runs for every failing (experiment, variant): its active elements switched off one at a time, in
  the experiment's order, until one makes the claim come out (the later ones are then not tried). Round r
  runs the r-th element of every experiment still unexplained, in parallel.
  Returns {(experiment, variant): [{"element", "description", "reproduced", "measured", "runs"}]}."""
  out: dict = {}
  queues = {}
  for name, variant in failing:
    exp = EXPERIMENTS[name]
    main = [done[Task(s, variant, followers, scenario_params).key()] for s in exp.specs]
    queues[(name, variant)], skipped = active_elements(exp, main)
    out[(name, variant)] = skipped
  while queues:
    plan, refs = Plan(), {}
    for (name, variant), todo in queues.items():
      e = todo[0]
      refs[(name, variant)] = (e, {s.label: plan.add(Task(s, variant, followers, scenario_params, (e,)),
                                                     slug(name, s.label, variant, "no", e.name))
                                   for s in EXPERIMENTS[name].specs})
    execute(plan, root, jobs, engine, logs, done, log)
    for (name, variant), (e, labels) in refs.items():
      ok, measured = EXPERIMENTS[name].judge({label: done[k] for label, k in labels.items()})
      runs = {label: done[k]["out"] for label, k in labels.items()}
      engines = sorted({done[k]["engine"] for k in labels.values()})
      out[(name, variant)].append({"element": e.name, "description": e.description, "status": "run",
                                   "reproduced": bool(ok), "measured": measured, "runs": runs,
                                   "engine": "/".join(engines)})
      rest = queues[(name, variant)][1:]
      if ok:
        out[(name, variant)] += [{"element": x.name, "description": x.description, "status": "not tried",
                                  "reproduced": None, "runs": {},
                                  "measured": f"not tried: the claim came out without the {e.name}"} for x in rest]
        rest = []
      if rest:
        queues[(name, variant)] = rest
      else:
        del queues[(name, variant)]
  return out


def limits_note(planner: str, by_label: dict[str, dict]) -> str:
  """Where the followers sat on a limit (the longest follower of each run): evidence beside the side runs."""
  key, what = ("plan_accel_max_s", "v_pid at the plan's a_max") if planner == "linear" else \
    ("gas_max_s", "gb at the gas ceiling")
  return f"{what}: " + ", ".join(f"{label} {_f(s[key], '.1f')} s" for label, s in by_label.items())


def experiment_entry(name: str, results: dict, causes: dict) -> dict:
  """paper.json's object for one experiment (see the module docstring and README)."""
  exp = EXPERIMENTS[name]
  variants = {}
  runs = {}
  for variant in VARIANTS[exp.planner]:
    ok, measured, by_label = results[(name, variant)]
    found = causes.get((name, variant), [])
    named = [c["element"] for c in found if c["reproduced"]]
    tried = [c["element"] for c in found if c["reproduced"] is not None]
    idle = [c["element"] for c in found if c["status"] == "inactive"]
    if not ok:
      measured += "; " + limits_note(exp.planner, by_label)
    if not ok and found:
      if named:
        measured += "; with " + " / ".join(f"no {n}" for n in named) + " it reproduces"
      elif tried:
        measured += "; switching off " + ", ".join(tried) + " one at a time does not make it reproduce"
      if idle:
        measured += " (never active, so not the cause: " + ", ".join(idle) + ")"
    variants[variant] = {"reproduced": ok, "measured": measured, "causes": named, "side_runs": found}
    for label, s in by_label.items():
      runs[f"{label}/{variant}"] = s
  authors = AUTHORS_VARIANT[exp.planner]
  other = [v for v in VARIANTS[exp.planner] if v != authors]
  measured = f"{authors}: {variants[authors]['measured']}. " + " ".join(
    f"{v} ({'reproduced' if variants[v]['reproduced'] else 'not reproduced'}): {variants[v]['measured']}."
    for v in other)
  return {"name": name, "claim": exp.claim, "criterion": exp.criterion,
          "settings": {s.label: s.describe() for s in exp.specs}, "runs": runs,
          "reproduced": variants[authors]["reproduced"], "verdict_variant": authors, "measured": measured,
          "variants": variants}


def build_parser() -> argparse.ArgumentParser:
  from tools.sim.cli import ENGINES, Bounded, OneLineParser
  p = OneLineParser(prog="longpilot paper", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                    epilog="experiments:\n" + "\n".join(f"  {e.name}: {e.claim}" for e in EXPERIMENTS.values()))
  p.add_argument("experiments", nargs="*", default=["all"], metavar="EXPERIMENT",
                 help=f"{', '.join(EXPERIMENTS)} or all (default)")
  p.add_argument("--out", type=Path, default=Path("out/paper"))
  p.add_argument("--followers", type=Bounded(1, ENGINES["lockstep"], integer=True), default=5)
  p.add_argument("--jobs", type=Bounded(1, 64, integer=True), default=os.cpu_count() or 1,
                 help="parallel runs (default: the number of CPUs)")
  p.add_argument("--engine", choices=list(ENGINES), default="lockstep",
                 help="lockstep (default: the full CAN path) or batch (the same verdicts, much faster, no rlogs)")
  p.add_argument("--scenario-param", action="append", default=[], metavar="NAME=VALUE",
                 help="change the paper's oscillation (the README's verdicts use its defaults)")
  p.add_argument("--no-causes", action="store_true", help="skip the side runs that look for a failing claim's cause")
  p.add_argument("--logs", action="store_true",
                 help="keep every run's rlogs (about 10 MB per run of 5 followers; off by default)")
  return p


def selected(names: list[str]) -> list[str]:
  if not names or names == ["all"]:
    return list(EXPERIMENTS)
  for n in names:
    if n not in EXPERIMENTS:
      close = difflib.get_close_matches(n, EXPERIMENTS, n=1)
      hint = f" (did you mean {close[0]}?)" if close else ""
      raise ValueError(f"unknown experiment {n!r}{hint}; choose from {', '.join(EXPERIMENTS)} or all")
  return list(dict.fromkeys(names))


def run_paper(names: list[str], out: Path, followers: int, jobs: int, engine: str, scenario_params: tuple = (),
              causes: bool = True, logs: bool = False, log=print) -> dict:
  """Everything `longpilot paper` does; returns paper.json's content."""
  from tools.analysis.outputs import atomic_dir, write_json
  from tools.analysis.paper_report import experiment_figures, write_paper_report
  t0 = time.monotonic()
  with atomic_dir(out, "paper") as root:
    plan, refs = plan_runs(names, followers, scenario_params)
    log(f"longpilot paper: {len(plan.tasks)} runs of {followers} followers, {jobs} at a time")
    done: dict = {}
    execute(plan, root, jobs, engine, logs, done, log)
    results = verdicts(names, refs, done)
    failing = [(n, v) for (n, v), (ok, _, _) in results.items()
               if not ok and v == AUTHORS_VARIANT[EXPERIMENTS[n].planner]]   # causes: for the authors' code
    found = find_causes(failing, followers, scenario_params, root, jobs, engine, logs, done, log) if causes else {}
    paper = {"experiments": [experiment_entry(n, results, found) for n in names], "followers": followers,
             "engine": engine, "scenario": {"name": "oscillation", "params": dict(scenario_params)},
             "runs_total": len(done), "jobs": jobs}
    for entry in paper["experiments"]:
      entry["figures"] = experiment_figures(root, entry)
    paper["runtime_s"] = round(time.monotonic() - t0, 1)
    # CPU seconds of every run: on an otherwise idle machine `all` takes about cpu_s / jobs (+ start-up)
    paper["cpu_s"] = round(sum(s["cpu_s"] for s in done.values()), 1)
    write_json(root / "paper.json", paper)
    write_paper_report(root, paper)
  return paper


def main(argv: list[str] | None = None) -> int:
  a = build_parser().parse_args(argv)
  from tools.analysis.outputs import check_output_dir
  from tools.sim.cli import one_line
  from tools.sim.scenarios import make_scenario, parse_scenario_params
  try:
    names = selected(a.experiments)
    params = parse_scenario_params("oscillation", a.scenario_param)
    make_scenario("oscillation", **params)   # check the values now
    check_output_dir(a.out)
    if a.logs and a.engine == "batch":
      raise ValueError("--logs: the batch engine writes no rlogs; use --engine lockstep for them")
  except ValueError as e:
    print(f"longpilot paper: {one_line(e)}", file=sys.stderr)
    return 2
  from tools.analysis.outputs import interrupt_on_sigterm
  try:
    with interrupt_on_sigterm():
      paper = run_paper(names, a.out, a.followers, a.jobs, a.engine, tuple(sorted(params.items())),
                        not a.no_causes, a.logs)
  except (ValueError, KeyError, OSError) as e:
    print(f"longpilot paper: {one_line(e)}", file=sys.stderr)
    return 2 if isinstance(e, (ValueError, KeyError)) else 1
  except KeyboardInterrupt:
    print(f"longpilot paper: interrupted; {a.out} left as it was", file=sys.stderr)
    return 130
  for e in paper["experiments"]:
    print(f"{e['name']:14s} {'REPRODUCED' if e['reproduced'] else 'not reproduced':15s} {e['measured']}")
  print(f"\nreport: {a.out / 'report.html'}\n{paper['runs_total']} runs in {paper['runtime_s']:.0f} s "
        f"({paper['cpu_s']:.0f} CPU s in the runs, {a.jobs} at a time)")
  return 0
