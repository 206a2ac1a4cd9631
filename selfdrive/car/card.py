"""card (100 Hz): `can` -> the car port's CarState -> engagement rules -> `carState`; `carControl` ->
the port's CarController -> `sendcan` + `carOutput` (what was actually encoded).

The port is found by CP.carName (selfdrive/car/car_helpers.py); card imports no car. At start the
port's init runs (again every disable_ecu.RETRY_S) until the port is ready (the Bosch radar silenced
over UDS, in pandad's diagnostic safety mode); then card publishes CarParams, which is pandad's cue to
arm the car's safety mode, and only then turns carControl into commands. CarParams are re-sent every
second until pandaStates shows the car's mode (a subscriber may join late), then every 50 s for the log.
Event-driven on both inputs: a `can` batch updates the car state at once, and a `carControl` is turned
into frames as soon as it arrives (no waiting for the next CAN batch).
"""
from __future__ import annotations

from selfdrive.car.car_helpers import get_interface
from selfdrive.car.disable_ecu import RETRY_S
from selfdrive.car.engagement import Engagement
from selfdrive.messaging import can_capnp_to_list, can_list_to_can_capnp, new_message, payload

CAR_PARAMS_PERIOD_S = 50.0
CAR_PARAMS_RETRY_S = 1.0
TIME_SLACK_S = 0.0005   # times are float seconds of 10 ms ticks: 0.2 + 0.1 must count as 0.3


class Card:
  subscribes = ("can", "carControl", "pandaStates")
  publishes = ("carState", "sendcan", "carParams", "carOutput")
  trigger = ("can", "carControl")
  rate_hz = 100.0

  def __init__(self, CP):
    self.CP = CP
    self.CI = get_interface(CP)(CP)
    self.engagement = Engagement(CP)
    self.has_car_state = False
    self.next_init_t: float | None = None
    self.last_car_params_t: float | None = None
    self.safety_model, self.safety_param = str(CP.safetyModel), int(CP.safetyParam)
    self._armed_msg, self._armed = None, False

  def _panda_armed(self, sm) -> bool:
    raw = sm.raw["pandaStates"]
    if raw is None:
      return False
    if raw is not self._armed_msg:   # judged once per pandaStates message (10 Hz), not per step
      ps = sm["pandaStates"]
      self._armed_msg = raw
      self._armed = len(ps) > 0 and ps[0].safetyModel == self.safety_model and ps[0].safetyParam == self.safety_param
    return self._armed

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    sends: list[tuple[int, bytes, int]] = []
    if sm.updated["can"]:
      msg = self.CI.update([(m.log_mono_time, can_capnp_to_list(m)) for m in sm.msgs["can"]])
      cs = payload(msg, "carState")
      self.engagement.update(cs)
      if not sm.valid["can"]:   # pandad saw the car's bus go silent
        cs.canValid = False
        msg.valid = False
      self.has_car_state = True
      out.append(("carState", msg))
    # after the update: the batch that shows the ECU silent sends no further request, so a 10 ms tick
    # never carries both start-up frames and commands (one sendcan per tick, as process replay sees it)
    if not self.CI.ready and (self.next_init_t is None or t + TIME_SLACK_S >= self.next_init_t):
      self.CI.init(self.CP, sends.extend)
      self.next_init_t = t + RETRY_S
    if self.CI.ready:
      period = CAR_PARAMS_PERIOD_S if self._panda_armed(sm) else CAR_PARAMS_RETRY_S
      if self.last_car_params_t is None or t - self.last_car_params_t + TIME_SLACK_S >= period:
        self.last_car_params_t = t
        msg = new_message("carParams")
        msg.carParams = self.CP
        out.append(("carParams", msg))
      if sm.updated["carControl"] and self.has_car_state:
        car_output, frames = self.CI.apply(sm["carControl"], int(t * 1e9))
        sends += frames
        out.append(("carOutput", car_output))
    if sends:
      out.append(("sendcan", can_list_to_can_capnp(sends, "sendcan")))
    return out


def main(argv: list[str] | None = None) -> int:
  from selfdrive.car.car_helpers import car_daemon_main
  return car_daemon_main("card", __doc__, Card, argv)


if __name__ == "__main__":
  raise SystemExit(main())
