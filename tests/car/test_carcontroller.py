"""CarControl -> frames -> decode: signals, the 50 Hz / 10 Hz schedule, UDS tester-present."""
from collections import Counter

import pytest

from opendbc.can import CANParser
from selfdrive.car.honda import hondacan
from selfdrive.car.honda.carcontroller import CarController
from selfdrive.messaging import new_message
from tests.controls.helpers import cp as car_params

CIVIC = "honda_civic_hatchback_ex_2017_can_generated"


def _cc(gb=0.0, active=True, state=1, lead=True):
  m = new_message("carControl")
  cc = m.carControl
  cc.enabled = cc.longActive = active
  cc.actuators.gb = gb
  cc.actuators.longControlState = state
  cc.hudControl.setSpeed, cc.hudControl.leadVisible, cc.hudControl.leadDistanceBars = 30.0, lead, 3
  return cc


def _cs(v=20.0, standstill=False):
  m = new_message("carState")
  m.carState.vEgo, m.carState.standstill = v, standstill
  return m.carState


def test_schedule_over_one_second():
  ctl = CarController(car_params())
  counts = Counter()
  tester = []
  for _ in range(100):
    for addr, dat, bus in ctl.update(_cc(0.1), _cs()):
      counts[addr] += 1
      assert bus == 1
      if addr == hondacan.RADAR_UDS_ADDR:
        tester.append(dat)
  assert counts == {0x1DF: 50, 0x1EF: 50, 0x30C: 10, 0x39F: 10, hondacan.RADAR_UDS_ADDR: 10}
  assert all(d == bytes.fromhex("023e800000000000") for d in tester)


def _decode(frames):
  cp = CANParser(CIVIC, [("ACC_CONTROL", 0), ("ACC_CONTROL_ON", 0), ("ACC_HUD", 0), ("RADAR_HUD", 0)], 1)
  assert cp.update([(1, [f for f in frames if f[0] != hondacan.RADAR_UDS_ADDR])])
  assert not cp.errors
  return cp.vl


@pytest.mark.parametrize("gb,accel,gas,braking", [
  (-1.0, -3.5, -30000, 1), (-0.5, -1.75, -30000, 1), (0.0, 0.0, -30000, 0),
  (0.3, 1.0, 1000, 0), (0.6, 2.0, 2000, 0), (0.9, 2.0, 2000, 0),
])
def test_gb_to_bosch_commands(gb, accel, gas, braking):
  vl = _decode(CarController(car_params()).update(_cc(gb), _cs()))
  acc = vl["ACC_CONTROL"]
  assert acc["ACCEL_COMMAND"] == pytest.approx(accel, abs=0.006)
  assert acc["GAS_COMMAND"] == pytest.approx(gas, abs=1)
  assert acc["BRAKE_REQUEST"] == braking and acc["BRAKE_LIGHTS"] == braking
  assert acc["CONTROL_ON"] == 5
  on = vl["ACC_CONTROL_ON"]
  fixed = (on["SET_TO_3"], on["CONTROL_ON"], on["SET_TO_FF"], on["SET_TO_75"], on["SET_TO_30"])
  assert fixed == (3, 1, 255, 0x75, 0x30)
  assert vl["ACC_HUD"]["ACC_ON"] == 1 and vl["RADAR_HUD"]["HUD_LEAD"] == 1


def test_inactive_sends_zero_and_gas_inactive():
  vl = _decode(CarController(car_params()).update(_cc(-0.7, active=False), _cs()))
  acc = vl["ACC_CONTROL"]
  assert acc["ACCEL_COMMAND"] == 0.0 and acc["GAS_COMMAND"] == -30000 and acc["CONTROL_ON"] == 0
  assert acc["BRAKE_REQUEST"] == 0
  assert vl["ACC_HUD"]["CRUISE_SPEED"] == 255


def test_stopping_and_starting_flags():
  vl = _decode(CarController(car_params()).update(_cc(-0.5, state=2), _cs(0.0, standstill=True)))
  assert vl["ACC_CONTROL"]["STANDSTILL"] == 1 and vl["ACC_CONTROL"]["STANDSTILL_RELEASE"] == 0
  vl = _decode(CarController(car_params()).update(_cc(0.1, state=3), _cs(0.0, standstill=True)))
  assert vl["ACC_CONTROL"]["STANDSTILL"] == 0 and vl["ACC_CONTROL"]["STANDSTILL_RELEASE"] == 1


def test_radar_disable_sequence():
  frames = hondacan.radar_disable_frames()
  assert [(a, d.hex()) for a, d, _ in frames] == [(0x18DAB0F1, "0210030000000000"), (0x18DAB0F1, "0328830300000000")]
