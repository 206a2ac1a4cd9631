"""MPC benchmark: each grid (paper, op10s) x solver (compiled, casadi, ipopt) on the same problems.

Problems: the planner inputs of a follower tracking the paper's oscillating lead (25 -> 30 -> 25
m/s), recorded once with the compiled planner in a closed loop, then replayed into every solver
(warm-started as on the car). Timing: the whole planner update (solve + Python around it).
Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parents[1])  # not bench/: bench/can.py would shadow python-can

from types import SimpleNamespace  # noqa: E402

from selfdrive.car.honda.interface import CarInterface  # noqa: E402
from selfdrive.controls.lib.planners.long_mpc import MpcPlanner  # noqa: E402

DT = 0.05
N_PLANS = 600   # 30 s of planning


def lead_speed(t: float) -> float:
  return float(np.interp(t, [0, 5, 10, 15, 20], [25, 25, 30, 30, 25]))


def record_inputs(CP):
  planner = MpcPlanner(CP, "casadi")
  v, gap = 25.0, 4.0 + 1.8 * 25.0
  inputs, a = [], 0.0
  for i in range(N_PLANS):
    t = i * DT
    vl = lead_speed(t)
    al = (lead_speed(t + DT) - vl) / DT
    cs = SimpleNamespace(vEgo=v, aEgo=a, cruiseState=SimpleNamespace(enabled=True, speed=35.0))
    ld = SimpleNamespace(dRel=gap, vLead=vl, aLeadK=al, aLeadTau=1.5, status=True)
    inputs.append((cs, ld, t))
    plan = planner.update(cs, ld, t)
    a = plan.a_target
    v = max(v + a * DT, 0.0)
    gap += (vl - v) * DT
  return inputs


def time_solver(CP, solver, inputs):
  planner = MpcPlanner(CP, solver)
  times = []
  for cs, ld, t in inputs:
    t0 = time.perf_counter()
    planner.update(cs, ld, t)
    times.append((time.perf_counter() - t0) * 1e3)
  return np.percentile(times, 50), np.percentile(times, 99)


def main() -> None:
  out = {}
  for grid in ("paper", "op10s"):
    CP = CarInterface.get_params(planner="mpc", overrides={"plannerParams.mpcGrid": grid})
    inputs = record_inputs(CP)
    for solver in ("compiled", "casadi", "ipopt"):
      p50, p99 = time_solver(CP, solver, inputs)
      out[f"mpc_{grid}_{solver}_p50_ms"] = round(float(p50), 3)
      out[f"mpc_{grid}_{solver}_p99_ms"] = round(float(p99), 3)
    best = min(out[f"mpc_{grid}_compiled_p99_ms"], out[f"mpc_{grid}_casadi_p99_ms"])
    out[f"mpc_{grid}_ipopt_vs_best_p50_x"] = round(
      out[f"mpc_{grid}_ipopt_p50_ms"] / min(out[f"mpc_{grid}_compiled_p50_ms"], out[f"mpc_{grid}_casadi_p50_ms"]), 1)
    out[f"mpc_{grid}_best_p99_ms"] = best
  print(json.dumps(out))


if __name__ == "__main__":
  main()
