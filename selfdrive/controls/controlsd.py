"""controlsd (100 Hz): carState + longitudinalPlan -> carControl + controlsState.

Engagement follows card's decision, carState.cruiseState.enabled (its rising edge engages) and
carState.buttonEnable (a new engagement request while cruise stays on). Brake, main off,
invalid CAN, a stale (> 0.5 s) or invalid plan disengage: zero command, PID reset, and the reason
in controlsState.disengageReason; the fault latches until the driver engages again.
"""
from __future__ import annotations

import math

from selfdrive.controls.lib.longcontrol import LongControl
from selfdrive.messaging import new_event

PLAN_STALE_S = 0.5
MISMATCH_S = 0.3        # engaged while the panda does not allow controls for this long: disengage


class Controlsd:
  subscribes = ("carState", "longitudinalPlan", "pandaStates")
  publishes = ("carControl", "controlsState")
  trigger = ("carState",)
  rate_hz = 100.0

  def __init__(self, CP):
    self.CP = CP
    self.LoC = LongControl(CP)
    self.enabled = False
    self.prev_cruise_enabled = False
    self.disengage_reason = ""
    self.mismatch_since: float | None = None

  def _faults(self, sm, cs, plan_age: float) -> str:
    if cs.brakePressed:
      return "brake_pressed"
    if not cs.cruiseState.available:
      return "main_off"
    if not cs.canValid or not sm.valid["carState"]:
      return "can_invalid"
    if sm.recv_count["longitudinalPlan"] == 0 or plan_age > PLAN_STALE_S:
      return "plan_stale"
    if not sm.valid["longitudinalPlan"]:
      return "plan_invalid"
    if not (math.isfinite(cs.vEgo) and math.isfinite(cs.aEgo)):
      return "car_state_invalid"
    return ""

  def _mismatch(self, sm, t: float) -> str:
    """The panda refuses controls while we are engaged (it missed the engagement, or a safety rule
    fired that the car state does not show): openpilot's controlsMismatch."""
    states = sm["pandaStates"]
    if not self.enabled or sm.recv_count["pandaStates"] == 0 or not len(states) or states[0].controlsAllowed:
      self.mismatch_since = None
      return ""
    if self.mismatch_since is None:
      self.mismatch_since = t
    return "controls_mismatch" if t - self.mismatch_since > MISMATCH_S else ""

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    cs, plan = sm["carState"], sm["longitudinalPlan"]
    plan_age = t - sm.logMonoTime["longitudinalPlan"] / 1e9
    cruise = bool(cs.cruiseState.enabled)
    fault = self._faults(sm, cs, plan_age) or self._mismatch(sm, t)
    # Engage on cruise's rising edge, or on card's engagement request while cruise is on (a second
    # press after a refused or dropped engagement). The button rules themselves are card's.
    if cruise and (not self.prev_cruise_enabled or cs.buttonEnable) and not fault and not self.enabled:
      self.enabled, self.disengage_reason = True, ""
      self.mismatch_since = None
    if self.enabled and not cruise:
      self.enabled, self.disengage_reason = False, "cruise_off"
    if self.enabled and fault:
      self.enabled, self.disengage_reason = False, fault
    if cruise and not self.enabled and fault:
      self.disengage_reason = fault  # engaging is blocked: say why
    self.prev_cruise_enabled = cruise

    v_ego = cs.vEgo if math.isfinite(cs.vEgo) else 0.0
    out = self.LoC.update(self.enabled, v_ego, cs.brakePressed, cs.gasPressed, cs.standstill,
                          cs.cruiseState.standstill, plan.vTarget, plan.aTarget, plan.vStart, plan.aStart,
                          plan.aTargetMin, plan.aTargetMax, plan_age)

    cc_msg, cc = new_event("carControl")
    cc.enabled = self.enabled
    cc.longActive = self.enabled and not cs.gasPressed
    act = cc.init("actuators")
    act.gb, act.accel = float(out.gb), float(out.control)
    act.gas, act.brake = float(out.gas), float(out.brake)
    act.longControlState = int(out.state)
    hud = cc.init("hudControl")
    hud.setSpeed = float(cs.cruiseState.speed)
    hud.leadVisible = bool(plan.hasLead)
    hud.leadDistanceBars = 3

    cs_msg, ctl = new_event("controlsState")
    ctl.enabled = self.enabled
    ctl.active = self.enabled
    ctl.longControlState = int(out.state)
    ctl.vPid, ctl.aPid = float(out.v_pid), float(out.a_pid)
    ctl.upAccelCmd, ctl.uiAccelCmd, ctl.ufAccelCmd = float(out.p), float(out.i), float(out.f)
    ctl.control, ctl.gb = float(out.control), float(out.gb)
    ctl.vTarget, ctl.aTarget = float(plan.vTarget), float(plan.aTarget)
    ctl.vEgo = float(v_ego)
    ctl.disengageReason = self.disengage_reason
    ctl.planAge = float(plan_age) if sm.recv_count["longitudinalPlan"] else -1.0
    return [("carControl", cc_msg), ("controlsState", cs_msg)]


def main(argv: list[str] | None = None) -> int:
  from selfdrive.car.car_helpers import car_daemon_main
  return car_daemon_main("controlsd", __doc__, Controlsd, argv)


if __name__ == "__main__":
  raise SystemExit(main())
