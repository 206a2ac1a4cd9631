"""plannerd (20 Hz): carState + radarState (+ controlsState.vPid) -> longitudinalPlan. Pure step class + daemon shell.

The linear planner's coasting limit is evaluated at the PID setpoint, as in the authors' fork: plannerd
reads controlsState.vPid, the last control step's value (in the lockstep simulator plannerd runs before
controlsd in a tick, so it is the previous 10 ms step's, as on the car). Before controlsd has published,
or if it publishes a non-finite value, v_pid = v_ego.
"""
from __future__ import annotations

import math

from selfdrive.controls.lib.planners import make_planner
from selfdrive.messaging import new_event


class Plannerd:
  subscribes = ("carState", "radarState", "controlsState")
  publishes = ("longitudinalPlan",)
  trigger = ("radarState",)
  rate_hz = 20.0

  def __init__(self, CP, mpc_solver: str = "auto", record_solve_time: bool = True):
    self.CP = CP
    self.planner = make_planner(CP, mpc_solver)
    # Wall-clock solve times make logs differ run to run; the lockstep simulator turns them off
    # so the same inputs give byte-identical logs (bench/mpc.py measures solver time).
    self.record_solve_time = record_solve_time

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    cs, lead = sm["carState"], sm["radarState"].leadOne
    inputs_ok = all(math.isfinite(x) for x in (cs.vEgo, cs.aEgo, lead.dRel, lead.vLead, lead.aLeadK))
    msg, lp = new_event("longitudinalPlan")
    if not inputs_ok:
      # Documented safe state: an invalid plan holding the car's speed; controlsd disengages on it.
      lp.vTarget, lp.vStart, lp.source = (cs.vEgo if math.isfinite(cs.vEgo) else 0.0), 0.0, "invalid_input"
      msg.valid = False
      return [("longitudinalPlan", msg)]
    v_pid = sm["controlsState"].vPid if sm.recv_count["controlsState"] else math.nan
    plan = self.planner.update(cs, lead, t, v_pid if math.isfinite(v_pid) else None)
    lp.vTarget, lp.aTarget = float(plan.v_target), float(plan.a_target)
    lp.vStart, lp.aStart = float(plan.v_start), float(plan.a_start)
    lp.source = plan.source
    lp.solverExecutionTime = float(plan.solve_time) if self.record_solve_time else 0.0
    lp.hasLead = bool(plan.has_lead)
    lp.aTargetMin, lp.aTargetMax = float(plan.a_min), float(plan.a_max)
    lp.mpcSolutionValid = bool(plan.valid)
    lp.vCruise = float(cs.cruiseState.speed)
    msg.valid = bool(plan.valid and sm.valid["carState"] and sm.valid["radarState"])
    return [("longitudinalPlan", msg)]


def main(argv: list[str] | None = None) -> int:
  from selfdrive.car.car_helpers import car_daemon_main
  return car_daemon_main("plannerd", __doc__, Plannerd, argv)


if __name__ == "__main__":
  raise SystemExit(main())
