"""Frames built with the packer -> CarState: values, buttons, engagement, canValid."""
import pytest

from selfdrive.car.honda.carstate import CarState
from selfdrive.car.honda.values import CruiseButtons
from tests.controls.helpers import cp as car_params
from tools.sim.civic_can import CarInputs, CivicCanEmitter

MS = 1_000_000


class Bench:
  def __init__(self):
    self.CP = car_params()
    self.CS = CarState(self.CP)
    self.parser = CarState.get_can_parser(self.CP)
    self.emit = CivicCanEmitter()
    self.frame = 0

  def run(self, n=1, drop=(), corrupt=(), **inputs):
    s = CarInputs(**inputs)
    for _ in range(n):
      frames = [f for f in self.emit.frames(self.frame, s) if f[0] not in drop]
      frames = [(a, d[:-1] + bytes([d[-1] ^ 0x0F]), b) if a in corrupt else (a, d, b) for a, d, b in frames]
      self.parser.update([(self.frame * 10 * MS, frames)])
      out = self.CS.update(self.parser).carState
      self.frame += 1
    return out


def test_speeds_and_pedals():
  b = Bench()
  cs = b.run(200, v=20.0, wheel_offsets=(0.1, -0.1, 0.05, -0.05))
  assert cs.vEgoRaw == pytest.approx(20.0, abs=0.01)
  assert cs.vEgo == pytest.approx(20.0, abs=0.01) and cs.aEgo == pytest.approx(0.0, abs=0.05)
  assert cs.wheelSpeeds.fl == pytest.approx(20.1, abs=0.01)
  assert not cs.gasPressed and not cs.brakePressed and not cs.standstill
  assert cs.canValid and cs.cruiseState.available
  cs = b.run(5, v=20.0, gas_pedal=0.3, brake_pressed=False)
  assert cs.gasPressed
  cs = b.run(5, v=20.0, brake_pressed=True)
  assert cs.brakePressed


def test_aego_from_kalman_filter_tracks_a_ramp():
  b = Bench()
  v = 10.0
  for _ in range(300):
    v += 1.0 * 0.01
    cs = b.run(1, v=v)
  assert cs.aEgo == pytest.approx(1.0, abs=0.05)
  assert cs.vEgo == pytest.approx(v, abs=0.05)


def test_standstill():
  b = Bench()
  assert b.run(20, v=0.0).standstill
  assert not b.run(20, v=1.0).standstill


def _press(b, button, v=20.0, **kw):
  """Hold a button for 12 frames (3 SCM_BUTTONS frames), then release; events of the whole press."""
  events = []
  for _ in range(12):
    cs = b.run(1, v=v, buttons=button, **kw)
    events += [(e.type, e.pressed) for e in cs.buttonEvents]
  for _ in range(8):
    cs = b.run(1, v=v, **kw)
    events += [(e.type, e.pressed) for e in cs.buttonEvents]
  return cs, events


def test_button_events_press_and_release():
  b = Bench()
  b.run(20, v=20.0)
  _, events = _press(b, CruiseButtons.DECEL_SET)
  assert events == [("decelCruise", True), ("decelCruise", False)]
  _, events = _press(b, CruiseButtons.CANCEL)
  assert events == [("cancel", True), ("cancel", False)]


@pytest.mark.parametrize("button", [CruiseButtons.DECEL_SET, CruiseButtons.RES_ACCEL])
def test_engage_on_release_of_set_or_resume_with_main_on(button):
  b = Bench()
  b.run(20, v=20.0)
  for _ in range(12):
    cs = b.run(1, v=20.0, buttons=button)
    assert not cs.cruiseState.enabled      # not on the press: on the release
  cs, _ = _press(b, button)
  assert cs.cruiseState.enabled and cs.cruiseState.speed == pytest.approx(33.0)


def test_no_engage_with_main_off():
  b = Bench()
  b.run(20, v=20.0, main_on=False)
  cs, _ = _press(b, CruiseButtons.DECEL_SET, main_on=False)
  assert not cs.cruiseState.enabled


@pytest.mark.parametrize("how", ["main", "cancel", "main_off", "brake_rising"])
def test_disengage(how):
  b = Bench()
  b.run(20, v=20.0)
  cs, _ = _press(b, CruiseButtons.DECEL_SET)
  assert cs.cruiseState.enabled
  if how == "main":
    cs, _ = _press(b, CruiseButtons.MAIN)
  elif how == "cancel":
    cs, _ = _press(b, CruiseButtons.CANCEL)
  elif how == "main_off":
    cs = b.run(12, v=20.0, main_on=False)
  else:
    cs = b.run(3, v=20.0, brake_pressed=True)
  assert not cs.cruiseState.enabled


def test_brake_held_at_standstill_allows_engage_but_not_while_moving():
  b = Bench()
  b.run(20, v=0.0, brake_pressed=True)
  cs, _ = _press(b, CruiseButtons.DECEL_SET, v=0.0, brake_pressed=True)
  assert cs.cruiseState.enabled          # held brake (no rising edge) at standstill
  cs = b.run(3, v=1.0, brake_pressed=True)
  assert not cs.cruiseState.enabled      # held brake while moving disengages


def test_can_invalid_on_missing_message_and_bad_checksums():
  b = Bench()
  assert b.run(50, v=20.0).canValid
  cs = b.run(30, v=20.0, drop=(0x17C,))   # POWERTRAIN_DATA gone: timeout after 10 periods + 5 checks
  assert not cs.canValid
  b2 = Bench()
  b2.run(50, v=20.0)
  cs = b2.run(30, v=20.0, corrupt=(0x158,))
  assert not cs.canValid and cs.canErrorCount >= 30
