"""Honda Civic Bosch CarState: powertrain CAN -> CarState (capnp).

vEgoRaw is the mean of the four wheel speeds; vEgo and aEgo come from a Kalman filter on it
(speed_filter: a pure step on scalars or NumPy arrays, for a batch engine too). The cruise buttons
become buttonEvents and MAIN_ON cruiseState.available; engaging from them is card's job
(selfdrive/car/engagement.py), not the port's. brakePressed as openpilot's Honda port for cars without
the alternate brake message: BRAKE_PRESSED, or BRAKE_SWITCH on two POWERTRAIN_DATA frames in a row
(the switch alone has single-frame noise).
"""
from __future__ import annotations

from opendbc.can.parser import CANParser
from selfdrive.car.honda.values import CanBus, CruiseButtons
from selfdrive.common.numeric import where
from selfdrive.common.realtime import DT_CTRL
from selfdrive.common.simple_kalman import kf1d_update
from selfdrive.messaging import new_event

KPH_TO_MS = 1.0 / 3.6
SPEED_KF_GAIN = (0.17406039, 1.65925647)   # openpilot's steady-state gain at 100 Hz
SPEED_KF_RESET = 2.0                        # m/s: a jump this large re-initialises the filter
STANDSTILL_SPEED = 0.01                      # m/s

BUTTON_TYPE = {
  CruiseButtons.MAIN: "altButton1",
  CruiseButtons.CANCEL: "cancel",
  CruiseButtons.DECEL_SET: "decelCruise",
  CruiseButtons.RES_ACCEL: "accelCruise",
}

WHEEL_SIGNALS = tuple(f"WHEEL_SPEED_{w}" for w in ("FL", "FR", "RL", "RR"))

# (message, expected Hz) checked for validity: timeouts make canValid false.
POWERTRAIN_MESSAGES = [
  ("ENGINE_DATA", 100), ("POWERTRAIN_DATA", 100), ("WHEEL_SPEEDS", 50), ("STANDSTILL", 50),
  ("SCM_BUTTONS", 25), ("SCM_FEEDBACK", 10), ("BRAKE_MODULE", 50), ("CAR_SPEED", 10),
]


def wheel_speed_mean(fl, fr, rl, rr):
  """vEgoRaw: the mean of the four wheel speeds (m/s), summed in this order; scalars or arrays."""
  return (fl + fr + rl + rr) / 4.0


def speed_filter(v_ego, a_ego, v_raw):
  """One 100 Hz step of the vEgo/aEgo filter: re-initialised on a jump of more than SPEED_KF_RESET."""
  reset = abs(v_raw - v_ego) > SPEED_KF_RESET
  return kf1d_update(where(reset, v_raw, v_ego), where(reset, 0.0, a_ego), v_raw, DT_CTRL, SPEED_KF_GAIN)


class CarState:
  def __init__(self, CP):
    self.CP = CP
    self.v_ego, self.a_ego = 0.0, 0.0
    self.cruise_buttons = CruiseButtons.NONE
    self.brake_switch_prev = self.brake_switch_active = False

  @staticmethod
  def get_can_parser(CP) -> CANParser:
    return CANParser(str(CP.dbcName), POWERTRAIN_MESSAGES, CanBus.powertrain)

  def update(self, cp: CANParser):
    """A new carState Event builder from the parser's latest values."""
    msg, ret = new_event("carState")
    ws = cp.vl["WHEEL_SPEEDS"]
    wheels = [ws[name] * KPH_TO_MS for name in WHEEL_SIGNALS]
    speeds = ret.init("wheelSpeeds")
    speeds.fl, speeds.fr, speeds.rl, speeds.rr = wheels
    v_raw = wheel_speed_mean(*wheels)
    ret.vEgoRaw = v_raw
    self.v_ego, self.a_ego = speed_filter(self.v_ego, self.a_ego, v_raw)
    ret.vEgo, ret.aEgo = self.v_ego, self.a_ego
    ret.standstill = not cp.vl["STANDSTILL"]["WHEELS_MOVING"] and v_raw < STANDSTILL_SPEED

    pt = cp.vl["POWERTRAIN_DATA"]
    ret.gasPressed = pt["PEDAL_GAS"] > 0
    for switch in cp.vl_all["POWERTRAIN_DATA"]["BRAKE_SWITCH"]:   # every frame of this update, in order
      self.brake_switch_active = bool(switch) and self.brake_switch_prev
      self.brake_switch_prev = bool(switch)
    ret.brakePressed = bool(pt["BRAKE_PRESSED"]) or self.brake_switch_active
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

    cruise = ret.init("cruiseState")
    cruise.available = main_on
    cruise.standstill = False
    ret.canValid = cp.can_valid and not cp.bus_timeout
    ret.canTimeout = cp.bus_timeout
    ret.canErrorCount = sum(cp.errors.values())
    msg.valid = ret.canValid
    return msg
