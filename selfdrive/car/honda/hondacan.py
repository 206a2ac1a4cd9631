"""Honda Bosch frames the stack sends: ACC commands, HUDs, and the radar's UDS silencing."""
from __future__ import annotations

from selfdrive.car.honda.values import ACCEL_GB_BP, ACCEL_GB_V, GAS_GB_BP, GAS_GB_V, GAS_INACTIVE, CanBus
from selfdrive.common.numeric import interp

# UDS on the Bosch radar (29-bit physical address). The radar is silenced at start-up (extended
# session, then communication control "disable RX and TX, suppress response"), and kept silent by
# a tester-present every 10 control frames (REFERENCE §4). Only tester-present passes the safety
# model while engaged: the start-up pair is sent under the diagnostics-only safety mode.
RADAR_UDS_ADDR = 0x18DAB0F1
UDS_EXTENDED_SESSION = bytes.fromhex("0210030000000000")
UDS_DISABLE_COMMS = bytes.fromhex("0328830300000000")
UDS_TESTER_PRESENT = bytes.fromhex("023e800000000000")


def gb_to_accel_command(gb):
  """The authors' Bosch mapping: gb in [-1, 1] -> ACCEL_COMMAND m/s^2."""
  return interp(gb, ACCEL_GB_BP, ACCEL_GB_V)


def gb_to_gas_command(gb):
  return interp(gb, GAS_GB_BP, GAS_GB_V) if gb > 0 else float(GAS_INACTIVE)


def create_acc_commands(packer, active: bool, gb: float, standstill: bool, standstill_release: bool,
                        bus: int = CanBus.powertrain) -> list[tuple[int, bytes, int]]:
  accel = gb_to_accel_command(gb) if active else 0.0
  gas = gb_to_gas_command(gb) if active else float(GAS_INACTIVE)
  braking = int(active and accel < 0)
  acc_control = {
    "CONTROL_ON": 5 if active else 0,
    "GAS_COMMAND": gas,
    "ACCEL_COMMAND": accel,
    "BRAKE_LIGHTS": braking,
    "BRAKE_REQUEST": braking,
    "STANDSTILL": int(active and standstill),
    "STANDSTILL_RELEASE": int(active and standstill_release),
  }
  acc_control_on = {"SET_TO_3": 0x03, "CONTROL_ON": int(active), "SET_TO_FF": 0xFF, "SET_TO_75": 0x75,
                    "SET_TO_30": 0x30}
  return [packer.make_can_msg("ACC_CONTROL", bus, acc_control),
          packer.make_can_msg("ACC_CONTROL_ON", bus, acc_control_on)]


def create_acc_hud(packer, active: bool, set_speed_mps: float, lead_visible: bool, distance_bars: int,
                   v_ego: float, bus: int = CanBus.powertrain) -> list[tuple[int, bytes, int]]:
  kph = 3.6
  acc_hud = {
    "PCM_SPEED": min(max(v_ego, 0.0) * kph, 250.0),
    "PCM_GAS": 0x7F,
    "CRUISE_SPEED": min(round(set_speed_mps * kph), 250) if active else 255,
    "ENABLE_MINI_CAR": 1,
    "HUD_DISTANCE": min(max(distance_bars, 0), 3),
    "HUD_LEAD": 2 if active and lead_visible else 1 if active else 0,
    "SET_ME_X01": 1,
    "SET_ME_X01_2": 1,
    "ACC_ON": int(active),
  }
  radar_hud = {"SET_TO_1": 1, "SET_TO_64": 0x64, "HUD_LEAD": int(active and lead_visible)}
  return [packer.make_can_msg("ACC_HUD", bus, acc_hud), packer.make_can_msg("RADAR_HUD", bus, radar_hud)]


def radar_disable_frames(bus: int = CanBus.powertrain) -> list[tuple[int, bytes, int]]:
  return [(RADAR_UDS_ADDR, UDS_EXTENDED_SESSION, bus), (RADAR_UDS_ADDR, UDS_DISABLE_COMMS, bus)]


def tester_present_frame(bus: int = CanBus.powertrain) -> tuple[int, bytes, int]:
  return RADAR_UDS_ADDR, UDS_TESTER_PRESENT, bus
