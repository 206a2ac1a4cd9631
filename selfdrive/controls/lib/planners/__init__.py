"""Planners: linear ACC, CasADi MPC, IDM. Chosen by CarParams.planner, never by editing code."""
from __future__ import annotations

from selfdrive.controls.lib.planners.base import PLAN_DT, Plan, Planner, interpolate_plan

__all__ = ["Plan", "Planner", "PLAN_DT", "interpolate_plan", "make_planner"]


def make_planner(CP, mpc_solver: str = "auto") -> Planner:
  kind = str(CP.planner)
  if kind == "linear":
    from selfdrive.controls.lib.planners.linear_acc import LinearAccPlanner
    return LinearAccPlanner(CP)
  if kind == "mpc":
    from selfdrive.controls.lib.planners.long_mpc import MpcPlanner
    return MpcPlanner(CP, solver=mpc_solver)
  if kind == "idm":
    from selfdrive.controls.lib.planners.idm import IdmPlanner
    return IdmPlanner(CP)
  raise ValueError(f"unknown planner {kind!r}; choose linear, mpc or idm")
