"""MPC planner: a real CasADi optimisation each planner step (REFERENCE §1, §7).

It solves from the surrogate start state (v_start, a_start), advanced every step by the plan
interpolation, and outputs a_target (and v_target) at the end of the first interval. a_target is
only held to the Bosch command range [-3.5, 2.0] m/s^2, not to the cruise comfort table: the fork
(openpilot 0.8.3) does not clip the MPC's solution either. Rules as openpilot's: no lead -> a virtual
lead 50 m ahead at v_ego + 10 m/s; the warm start is dropped when the lead is new or jumps by more than
2.5 m; NaN, a backwards plan or a plan through the lead resets the solver and the start state.

`plannerParams.mpcIterations`: 0 = solve to convergence each call; n >= 1 = n real-time iterations
(full Gauss-Newton steps) per call, warm-started from the previous solution without shifting it, as
the authors' ACADO code ran (n = 1).

Solvers: "compiled" (the SCons-built C library), "casadi" (the same SQP in-process), "ipopt"
(baseline only, always converged), "auto" = compiled when its build matches this formulation, else casadi.
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from selfdrive.common.numeric import is_scalar
from selfdrive.controls.lib.drive_helpers import ACCEL_HARD_MAX, ACCEL_HARD_MIN, accel_limits
from selfdrive.controls.lib.planners.base import PLAN_DT, Plan, interpolate_plan
from selfdrive.controls.lib.planners.mpc_problem import (
  GRIDS,
  PARAM_NAMES,
  CasadiSolver,
  casadi_function,
  compiled_solver,
  ipopt_function,
)

VIRTUAL_LEAD_DISTANCE = 50.0   # m
VIRTUAL_LEAD_SPEED_MARGIN = 10.0  # m/s
LEAD_JUMP = 2.5                # m
BACKWARDS_SPEED = -0.01        # m/s
CRASH_MARGIN = -50.0           # m: a plan this far through the lead is numerically broken


def mpc_solver(grid: str, solver: str = "auto", iterations: int = 0):
  """(callable (params, jerk_guess) -> (jerk, traj, cost), name actually used). iterations: 0 = converged,
  else the real-time iteration (the caller runs it `iterations` times)."""
  if grid not in GRIDS:
    raise ValueError(f"unknown MPC grid {grid!r}; choose one of {', '.join(GRIDS)}")
  step = 0 if iterations == 0 else 1
  if solver in ("auto", "compiled"):
    fn = compiled_solver(grid, step)
    if fn is not None:
      return fn, "compiled"
    if solver == "compiled":
      raise FileNotFoundError(f"no compiled MPC solver for grid {grid!r} built from this source: run `make setup`")
    warnings.warn(f"compiled MPC solver for grid {grid!r} missing or stale; using the in-process CasADi SQP "
                  "(run `make setup` to build it)", RuntimeWarning, stacklevel=3)
    return CasadiSolver(casadi_function(grid, step)), "casadi"
  if solver == "casadi":
    return CasadiSolver(casadi_function(grid, step)), "casadi"
  if solver == "ipopt":
    return CasadiSolver(ipopt_function(grid)), "ipopt"
  raise ValueError(f"unknown MPC solver {solver!r}; choose auto, compiled, casadi or ipopt")


class MpcPlanner:
  """One MPC per element: the lockstep's single planner (scalar inputs and outputs), or a batch's (tools/sim/batch:
  inputs as arrays, one row each, every row with its own parameters, warm start and surrogate start state). The
  rules below are written once on arrays; a scalar call is a batch of one, with the same arithmetic."""
  source = "mpc"

  def __init__(self, CP, solver: str = "auto"):
    pp = CP.plannerParams
    self.iterations = int(pp.mpcIterations)
    self.fn, self.solver_name = mpc_solver(str(pp.mpcGrid), solver, self.iterations)
    self.calls = 1 if self.iterations == 0 or self.solver_name == "ipopt" else self.iterations
    self.grid = GRIDS[str(pp.mpcGrid)]
    # columns 5.. of the NLP parameters: floats of one CarParams, or one value per row (a batch's arrays)
    self.weights = [pp.mpcTimeHeadway, pp.jamDistance, pp.wTtc, pp.wDist, pp.wAccel, pp.wJerk, pp.aLeadTau,
                    pp.mpcBrakeDecel]
    self.dt_hat = float(CP.radarTimeStep)
    self.params = self.guess = None
    self.v_start = self.a_start = None
    self.a_target = 0.0
    self.prev_lead_status = False
    self.prev_x_lead = 0.0
    self.resets = 0
    self.last_traj: np.ndarray | None = None

  def _init_rows(self, n: int) -> None:
    self.params = np.zeros((n, len(PARAM_NAMES)))
    self.params[:, 5:] = np.column_stack([np.broadcast_to(np.asarray(w, float), (n,)) for w in self.weights])
    self.guess = np.zeros((n, self.grid.n))   # jerks; zero = ACADO's initialisation by forward simulation
    self.a_target = np.zeros(n)
    self.prev_lead_status = np.zeros(n, dtype=bool)
    self.prev_x_lead = np.zeros(n)

  def _solve(self, rows) -> tuple[np.ndarray, np.ndarray]:
    """(jerk (n, N), traj (n, 4, N+1)) of the rows given, one compiled (or CasADi) solve after another: per
    row the call costs less than CasADi's map over the batch would (bench/batch.py). A solver failure is a
    row of NaN (an invalid plan, reset below), never an exception that stops the others."""
    jerks, trajs = np.full((len(rows), self.grid.n), np.nan), np.full((len(rows), 4, self.grid.n + 1), np.nan)
    for k, r in enumerate(rows):
      jerk = self.guess[r]
      try:
        for _ in range(self.calls):
          jerk, traj, _ = self.fn(self.params[r], jerk)
      except RuntimeError:
        continue
      jerks[k], trajs[k] = jerk, traj
    return jerks, trajs

  def update(self, car_state, lead, t: float, v_pid=None, rows=None) -> Plan:
    """rows: the rows to plan (a batch's vehicles with valid inputs; default all). The others keep their state
    and get NaN outputs."""
    t0 = time.perf_counter()
    scalar = is_scalar(car_state.vEgo)
    v_ego, a_ego = np.atleast_1d(np.asarray(car_state.vEgo, float)), np.atleast_1d(np.asarray(car_state.aEgo, float))
    enabled = np.atleast_1d(np.asarray(car_state.cruiseState.enabled, bool))
    status = np.atleast_1d(np.asarray(lead.status, bool))
    d_rel, v_lead0, a_lead0 = (np.atleast_1d(np.asarray(x, float)) for x in (lead.dRel, lead.vLead, lead.aLeadK))
    n = len(v_ego)
    rows = np.arange(n) if rows is None else np.asarray(rows, dtype=int)
    if self.params is None:
      self._init_rows(n)
      self.v_start, self.a_start = v_ego.copy(), a_ego.copy()
    else:
      v_start, a_start = interpolate_plan(self.v_start, self.a_start, self.a_target, self.dt_hat, PLAN_DT)
      self.v_start = np.where(enabled, np.maximum(v_start, 0.0), v_ego)
      self.a_start = np.where(enabled, a_start, a_ego)
    sel = np.zeros(n, dtype=bool)
    sel[rows] = True
    # no lead: a virtual lead 50 m ahead at v_ego + 10 m/s
    x_lead = np.where(status, d_rel, VIRTUAL_LEAD_DISTANCE)
    v_lead = np.where(status, v_lead0, v_ego + VIRTUAL_LEAD_SPEED_MARGIN)
    a_lead = np.where(status, a_lead0, 0.0)
    new_lead = sel & status & (~self.prev_lead_status | (np.abs(x_lead - self.prev_x_lead) > LEAD_JUMP))
    self.guess[new_lead] = 0.0   # re-initialise: the old solution was for another lead
    self.prev_lead_status = np.where(sel, status, self.prev_lead_status)
    self.prev_x_lead = np.where(sel, x_lead, self.prev_x_lead)

    self.params[rows, :5] = np.column_stack([self.v_start, self.a_start, x_lead, v_lead, a_lead])[rows]
    jerk, traj = self._solve(rows)
    v_plan = traj[:, 1]
    valid = np.all(np.isfinite(traj), axis=(1, 2))
    backwards = valid & (np.min(v_plan, axis=1) < BACKWARDS_SPEED)
    crashing = valid & status[rows] & np.any(traj[:, 3] - traj[:, 0] < CRASH_MARGIN, axis=1)
    reset = ~valid | ((backwards | crashing) & status[rows])
    self.resets += int(np.count_nonzero(reset))
    ok = rows[~reset]
    self.guess[ok] = jerk[~reset]
    self.guess[rows[reset]] = 0.0
    v_target, a_target = np.full(n, np.nan), np.full(n, np.nan)
    v_target[rows] = np.where(reset, v_ego[rows], v_plan[:, 1])
    a_target[rows] = np.where(reset, np.where(np.isfinite(a_ego[rows]), a_ego[rows], 0.0), traj[:, 2, 1])
    self.v_start[rows[reset]], self.a_start[rows[reset]] = v_ego[rows[reset]], 0.0
    if ok.size:
      self.last_traj = traj[~reset][0] if n == 1 else traj

    a_min, a_max = accel_limits(v_ego, status, a_lead0)
    a_target = np.minimum(np.maximum(a_target, ACCEL_HARD_MIN), ACCEL_HARD_MAX)
    self.a_target = np.where(sel, a_target, self.a_target)
    plan_valid = np.zeros(n, dtype=bool)
    plan_valid[rows] = ~reset
    out = (np.maximum(v_target, 0.0), a_target, self.v_start.copy(), self.a_start.copy(), a_min, a_max)
    if scalar:
      vt, at, vs, as_, lo, hi = (float(x[0]) for x in out)
      return Plan(vt, at, vs, as_, self.source, time.perf_counter() - t0, bool(status[0]), lo, hi, bool(plan_valid[0]))
    return Plan(*out[:4], self.source, time.perf_counter() - t0, status, *out[4:], plan_valid)
