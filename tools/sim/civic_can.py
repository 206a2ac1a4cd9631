"""The Civic's own powertrain messages, as the car sends them: real rates, counters, checksums.

Used by the simulated car (and by tests) to speak exactly what carstate and the safety model read.
"""
from __future__ import annotations

from dataclasses import dataclass

from opendbc.can.packer import CANPacker
from selfdrive.car.honda.values import CAR, DBC, CanBus, CruiseButtons

MS_TO_KPH = 3.6

# message -> period in 100 Hz frames (ENGINE/POWERTRAIN 100 Hz, WHEEL/STANDSTILL/BRAKE 50 Hz,
# SCM_BUTTONS 25 Hz, SCM_FEEDBACK and CAR_SPEED 10 Hz)
PERIODS = {"ENGINE_DATA": 1, "POWERTRAIN_DATA": 1, "WHEEL_SPEEDS": 2, "STANDSTILL": 2, "BRAKE_MODULE": 2,
           "SCM_BUTTONS": 4, "SCM_FEEDBACK": 10, "CAR_SPEED": 10}


@dataclass
class CarInputs:
  v: float = 0.0                  # m/s
  wheel_offsets: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # m/s per wheel
  gas_pedal: float = 0.0          # 0..1
  brake_pressed: bool = False
  main_on: bool = True
  buttons: int = CruiseButtons.NONE
  acc_status: bool = False


class CivicCanEmitter:
  def __init__(self, dbc: str = DBC[CAR.HONDA_CIVIC_BOSCH_2019], bus: int = CanBus.powertrain):
    self.packer = CANPacker(dbc)
    self.bus = bus

  def frames(self, frame: int, s: CarInputs) -> list[tuple[int, bytes, int]]:
    """Frames due at 100 Hz frame number `frame`."""
    kph = max(s.v, 0.0) * MS_TO_KPH
    pk, bus, out = self.packer, self.bus, []
    rpm = min(800.0 + 35.0 * kph, 6000.0)
    if frame % PERIODS["ENGINE_DATA"] == 0:
      out.append(pk.make_can_msg("ENGINE_DATA", bus, {"XMISSION_SPEED": min(kph, 250.0), "ENGINE_RPM": rpm,
                                                       "XMISSION_SPEED2": min(kph, 250.0)}))
    if frame % PERIODS["POWERTRAIN_DATA"] == 0:
      out.append(pk.make_can_msg("POWERTRAIN_DATA", bus, {
        "PEDAL_GAS": round(min(max(s.gas_pedal, 0.0), 1.0) * 255), "ENGINE_RPM": rpm,
        "GAS_PRESSED": int(s.gas_pedal > 0), "ACC_STATUS": int(s.acc_status),
        "BRAKE_SWITCH": int(s.brake_pressed), "BRAKE_PRESSED": int(s.brake_pressed)}))
    if frame % PERIODS["WHEEL_SPEEDS"] == 0:
      w = [min(max(s.v + o, 0.0) * MS_TO_KPH, 250.0) for o in s.wheel_offsets]
      out.append(pk.make_can_msg("WHEEL_SPEEDS", bus, {"WHEEL_SPEED_FL": w[0], "WHEEL_SPEED_FR": w[1],
                                                        "WHEEL_SPEED_RL": w[2], "WHEEL_SPEED_RR": w[3]}))
    if frame % PERIODS["STANDSTILL"] == 0:
      out.append(pk.make_can_msg("STANDSTILL", bus, {"WHEELS_MOVING": int(s.v > 0.01)}))
    if frame % PERIODS["BRAKE_MODULE"] == 0:
      out.append(pk.make_can_msg("BRAKE_MODULE", bus, {"BRAKE_PRESSED": int(s.brake_pressed)}))
    if frame % PERIODS["SCM_BUTTONS"] == 0:
      out.append(pk.make_can_msg("SCM_BUTTONS", bus, {"CRUISE_BUTTONS": s.buttons}))
    if frame % PERIODS["SCM_FEEDBACK"] == 0:
      out.append(pk.make_can_msg("SCM_FEEDBACK", bus, {"MAIN_ON": int(s.main_on)}))
    if frame % PERIODS["CAR_SPEED"] == 0:
      out.append(pk.make_can_msg("CAR_SPEED", bus, {"CAR_SPEED": min(kph, 655.35),
                                                     "ROUGH_CAR_SPEED": min(round(kph), 255)}))
    return out
