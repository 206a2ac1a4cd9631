"""Honda Civic Bosch CarState: powertrain CAN -> CarState (capnp).

vEgoRaw is the mean of the four wheel speeds; vEgo and aEgo come from a Kalman filter on it.
cruiseState.enabled follows the safety model's rules (REFERENCE §5): engage on the release
(falling edge) of SET or RESUME while MAIN_ON; disengage on MAIN or CANCEL, MAIN_ON = 0, or brake
(a rising edge, or held while moving). The set speed comes from configuration
(CarParams.plannerParams.cruiseSpeed): the buttons engage and disengage.
"""
from __future__ import annotations

from opendbc.can.parser import CANParser
from selfdrive.car.honda.values import CanBus, CruiseButtons
from selfdrive.common.realtime import DT_CTRL
from selfdrive.common.simple_kalman import KF1D
from selfdrive.messaging import new_message

KPH_TO_MS = 1.0 / 3.6
SPEED_KF_GAIN = (0.17406039, 1.65925647)   # openpilot's steady-state gain at 100 Hz
SPEED_KF_RESET = 2.0                        # m/s: a jump this large re-initialises the filter
STANDSTILL_SPEED = 0.01                      # m/s
MOVING_SPEED = 0.1                            # m/s, brake held while moving disengages

BUTTON_TYPE = {
  CruiseButtons.MAIN: "altButton1",
  CruiseButtons.CANCEL: "cancel",
  CruiseButtons.DECEL_SET: "decelCruise",
  CruiseButtons.RES_ACCEL: "accelCruise",
}

# (message, expected Hz) checked for validity: timeouts make canValid false.
POWERTRAIN_MESSAGES = [
  ("ENGINE_DATA", 100), ("POWERTRAIN_DATA", 100), ("WHEEL_SPEEDS", 50), ("STANDSTILL", 50),
  ("SCM_BUTTONS", 25), ("SCM_FEEDBACK", 10), ("BRAKE_MODULE", 50), ("CAR_SPEED", 10),
]


class CarState:
  def __init__(self, CP):
    self.CP = CP
    self.v_ego_kf = KF1D((0.0, 0.0), DT_CTRL, SPEED_KF_GAIN)
    self.cruise_buttons = CruiseButtons.NONE
    self.cruise_enabled = False
    self.brake_pressed_prev = False
    self.cruise_speed = float(CP.plannerParams.cruiseSpeed)

  @staticmethod
  def get_can_parser(CP) -> CANParser:
    return CANParser(str(CP.dbcName), POWERTRAIN_MESSAGES, CanBus.powertrain)

  def _speed(self, v_raw: float) -> tuple[float, float]:
    if abs(v_raw - self.v_ego_kf.x[0]) > SPEED_KF_RESET:
      self.v_ego_kf.reset(v_raw)
    return self.v_ego_kf.update(v_raw)

  def update(self, cp: CANParser):
    """A new carState Event builder from the parser's latest values."""
    msg = new_message("carState")
    ret = msg.carState
    ws = cp.vl["WHEEL_SPEEDS"]
    wheels = [ws[f"WHEEL_SPEED_{w}"] * KPH_TO_MS for w in ("FL", "FR", "RL", "RR")]
    ret.wheelSpeeds.fl, ret.wheelSpeeds.fr, ret.wheelSpeeds.rl, ret.wheelSpeeds.rr = wheels
    v_raw = sum(wheels) / 4.0
    ret.vEgoRaw = v_raw
    ret.vEgo, ret.aEgo = self._speed(v_raw)
    ret.standstill = not cp.vl["STANDSTILL"]["WHEELS_MOVING"] and v_raw < STANDSTILL_SPEED

    pt = cp.vl["POWERTRAIN_DATA"]
    ret.gasPressed = pt["PEDAL_GAS"] > 0
    brake = bool(pt["BRAKE_PRESSED"] or cp.vl["BRAKE_MODULE"]["BRAKE_PRESSED"])
    ret.brakePressed = brake
    main_on = bool(cp.vl["SCM_FEEDBACK"]["MAIN_ON"])

    prev, buttons = self.cruise_buttons, int(cp.vl["SCM_BUTTONS"]["CRUISE_BUTTONS"])
    events = []
    if buttons != prev:
      if prev in BUTTON_TYPE:
        events.append((False, BUTTON_TYPE[prev]))
      if buttons in BUTTON_TYPE:
        events.append((True, BUTTON_TYPE[buttons]))
    self.cruise_buttons = buttons
    be = ret.init("buttonEvents", len(events))
    for e, (pressed, kind) in zip(be, events):
      e.pressed, e.type = pressed, kind

    released_engage = prev in (CruiseButtons.DECEL_SET, CruiseButtons.RES_ACCEL) and buttons != prev
    if released_engage and main_on:
      self.cruise_enabled = True
    moving = v_raw > MOVING_SPEED
    if (buttons in (CruiseButtons.MAIN, CruiseButtons.CANCEL) or not main_on
            or (brake and (not self.brake_pressed_prev or moving))):
      self.cruise_enabled = False
    self.brake_pressed_prev = brake

    ret.cruiseState.available = main_on
    ret.cruiseState.enabled = self.cruise_enabled
    ret.cruiseState.speed = self.cruise_speed if self.cruise_enabled else 0.0
    ret.cruiseState.standstill = False
    ret.canValid = cp.can_valid and not cp.bus_timeout
    ret.canTimeout = cp.bus_timeout
    ret.canErrorCount = sum(cp.errors.values())
    msg.valid = ret.canValid
    return msg
