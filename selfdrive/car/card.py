"""card (100 Hz): `can` -> CarState -> `carState`; `carControl` -> CarController -> `sendcan`.

Event-driven on both inputs: a `can` batch from pandad updates the car state at once, and a
`carControl` is turned into frames as soon as it arrives (no waiting for the next CAN batch).
"""
from __future__ import annotations

from selfdrive.car.honda.carcontroller import CarController
from selfdrive.car.honda.carstate import CarState
from selfdrive.messaging import can_capnp_to_list, can_list_to_can_capnp, new_message

CAR_PARAMS_PERIOD_S = 50.0


class Card:
  subscribes = ("can", "carControl")
  publishes = ("carState", "sendcan", "carParams")
  trigger = ("can", "carControl")
  rate_hz = 100.0

  def __init__(self, CP):
    self.CP = CP
    self.CS = CarState(CP)
    self.cp = CarState.get_can_parser(CP)
    self.CC = CarController(CP)
    self.last_car_state = None
    self.last_car_params_t = -1e9

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    if t - self.last_car_params_t >= CAR_PARAMS_PERIOD_S:
      self.last_car_params_t = t
      msg = new_message("carParams")
      msg.carParams = self.CP
      out.append(("carParams", msg))
    if sm.updated["can"]:
      self.cp.update([(m.event.logMonoTime, can_capnp_to_list(m)) for m in sm.msgs["can"]])
      msg = self.CS.update(self.cp)
      if not sm.valid["can"]:   # pandad saw the car's bus go silent
        msg.carState.canValid = False
        msg.valid = False
      self.last_car_state = msg.carState
      out.append(("carState", msg))
    if sm.updated["carControl"] and self.last_car_state is not None:
      out.append(("sendcan", can_list_to_can_capnp(self.CC.update(sm["carControl"], self.last_car_state), "sendcan")))
    return out


def main(argv: list[str] | None = None) -> int:
  from selfdrive.car.car_helpers import car_daemon_main
  return car_daemon_main("card", __doc__, Card, argv)


if __name__ == "__main__":
  raise SystemExit(main())
