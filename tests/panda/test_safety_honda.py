"""Honda Bosch longitudinal safety, in the categories of panda's own safety tests."""
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from panda_shim.safety import SafetyMode, make_safety
from panda_shim.safety.base import HEARTBEAT_TIMEOUT_US
from panda_shim.safety.honda_bosch import TX_ALLOWED
from selfdrive.car.honda.values import CruiseButtons
from tests.panda.safety_harness import Harness, raw_acc_frame

TESTER_PRESENT = bytes.fromhex("023e800000000000")


# --- TX allowlist and relay malfunction -----------------------------------------------------

def test_tx_allowlist():
  h = Harness().engage()
  good = {0x1DF: h.acc_frame(-1.0)[1], 0x1EF: bytes(8), 0x1FA: bytes(8), 0x30C: bytes(8), 0x39F: bytes(8),
          0x18DAB0F1: TESTER_PRESENT}
  for addr in list(range(0x800)) + [0x18DAB0F1, 0x18DAB0F2, 0x18DA30F1]:
    for bus in (0, 1, 2):
      expected = addr in good and bus == 1
      assert h.safety.tx_hook(addr, good.get(addr, bytes(8)), bus, h.t_us) == expected, (hex(addr), bus)


def test_uds_only_tester_present():
  h = Harness().engage()
  assert h.tx((0x18DAB0F1, TESTER_PRESENT, 1))
  assert not h.tx((0x18DAB0F1, bytes.fromhex("0328830300000000"), 1))  # comm control: not while engaged
  assert not h.tx((0x18DAB0F1, bytes.fromhex("0210030000000000"), 1))


@pytest.mark.parametrize("addr", [0x1DF, 0x1EF, 0x30C, 0x39F])
def test_relay_malfunction_blocks_everything(addr):
  h = Harness().engage()
  assert h.tx(h.acc_frame(-1.0))
  h.safety.rx_hook(addr, bytes(8), 1, h.t_us)   # our own id arriving from the car side
  assert h.safety.relay_malfunction and not h.safety.controls_allowed
  for a in TX_ALLOWED:
    assert not h.safety.tx_hook(a, TESTER_PRESENT if a == 0x18DAB0F1 else bytes(8), 1, h.t_us)
  h.press(CruiseButtons.DECEL_SET)
  assert not h.safety.controls_allowed   # latched


def test_blocked_frames_are_counted():
  h = Harness()
  before = h.safety.counters.tx_blocked
  h.tx((0x123, bytes(8), 1))
  h.tx(h.acc_frame(-1.0))  # not engaged: nonzero accel
  assert h.safety.counters.tx_blocked == before + 2
  assert h.safety.counters.blocked_by_address == {0x123: 1, 0x1DF: 1}


# --- default state, engage, disengage ------------------------------------------------------

def test_default_controls_not_allowed():
  assert not make_safety(SafetyMode.HONDA_BOSCH_LONG).controls_allowed
  h = Harness()
  h.run(200)
  assert not h.safety.controls_allowed


@pytest.mark.parametrize("button", [CruiseButtons.DECEL_SET, CruiseButtons.RES_ACCEL])
def test_engage_on_falling_edge_with_main_on(button):
  h = Harness()
  h.run(120)
  h.run(8, buttons=button)
  assert not h.safety.controls_allowed      # pressing is not enough
  h.run(8, buttons=CruiseButtons.NONE)
  assert h.safety.controls_allowed


def test_no_engage_with_main_off():
  h = Harness()
  h.run(120, main_on=False)
  h.press(CruiseButtons.DECEL_SET)
  assert not h.safety.controls_allowed


@pytest.mark.parametrize("button", [CruiseButtons.MAIN, CruiseButtons.CANCEL])
def test_disengage_on_main_or_cancel(button):
  h = Harness().engage()
  h.run(4, buttons=button)
  assert not h.safety.controls_allowed


def test_disengage_on_main_off():
  h = Harness().engage()
  h.run(12, main_on=False)
  assert not h.safety.controls_allowed


def test_disengage_on_brake_rising_edge_and_while_moving():
  h = Harness().engage()
  h.run(1, brake_pressed=True)
  assert not h.safety.controls_allowed
  # held while moving: engaging does not stick
  h.press(CruiseButtons.DECEL_SET, brake_pressed=True)
  assert not h.safety.controls_allowed


def test_engage_with_brake_held_at_standstill():
  h = Harness()
  h.run(120, v=0.0, brake_pressed=True)
  h.press(CruiseButtons.DECEL_SET)
  assert h.safety.controls_allowed


def test_no_disengage_on_gas_but_no_longitudinal():
  h = Harness().engage()
  h.run(5, gas_pedal=0.3)
  assert h.safety.controls_allowed
  assert not h.tx(h.acc_frame(-1.0))
  assert not h.tx(h.acc_frame(0.0, 500))
  assert h.tx(h.acc_frame(0.0, -30000))    # a zero command is still allowed
  h.run(5, gas_pedal=0.0)
  assert h.tx(h.acc_frame(-1.0))


# --- RX validity and timeouts ---------------------------------------------------------------

def test_rx_bad_checksum_invalid_and_disengages():
  h = Harness().engage()
  addr, dat, bus = h.emit.frames(h.frame, h.inputs)[0]   # ENGINE_DATA
  bad = dat[:-1] + bytes([dat[-1] ^ 0x03])
  assert not h.safety.rx_hook(addr, bad, bus, h.t_us)
  assert not h.safety.controls_allowed
  assert h.safety.counters.rx_invalid == 1


def test_rx_counter_skips_invalid_at_five():
  h = Harness().engage()
  pk = h.packer
  counter = 0
  results = []
  for _ in range(6):
    counter = (counter + 2) % 4
    results.append(h.safety.rx_hook(*pk.make_can_msg("SCM_FEEDBACK", 1, {"MAIN_ON": 1, "COUNTER": counter})[:2], 1,
                                    h.t_us))
  assert results[:3] == [True, True, True]   # first frame sets the reference, then skips accumulate
  assert not results[-1]
  assert not h.safety.controls_allowed


@pytest.mark.parametrize("addr,period_frames", [(0x296, 4), (0x158, 1), (0x17C, 1), (0x326, 10)])
def test_rx_timeout_via_tick_clears_controls(addr, period_frames):
  h = Harness().engage()
  orig = h.emit.frames
  h.emit.frames = lambda f, s: [x for x in orig(f, s) if x[0] != addr]
  h.run(99 - period_frames)  # the last frame may be a period old: < 1 s (max(10 periods, 1 s) = 1 s for all four)
  assert h.safety.controls_allowed
  h.run(period_frames + 3)
  assert not h.safety.controls_allowed


def test_cannot_engage_while_a_message_is_lagging():
  h = Harness()
  orig = h.emit.frames
  h.emit.frames = lambda f, s: [x for x in orig(f, s) if x[0] != 0x158]
  h.run(150)
  h.press(CruiseButtons.DECEL_SET)
  assert not h.safety.controls_allowed


# --- heartbeat ------------------------------------------------------------------------------

def test_heartbeat_lost_stops_output():
  h = Harness().engage()
  assert h.tx(h.acc_frame(-1.0))
  h.run(HEARTBEAT_TIMEOUT_US // 10_000 + 2, heartbeat=False)
  assert h.safety.heartbeat_lost and not h.safety.controls_allowed
  assert not h.tx(h.acc_frame(0.0))              # no output at all, not even zero commands
  assert not h.tx((0x18DAB0F1, TESTER_PRESENT, 1))
  h.run(5)                                       # heartbeats resume: output may resume only after re-engaging
  assert not h.safety.heartbeat_lost and not h.safety.controls_allowed
  h.press(CruiseButtons.DECEL_SET)
  assert h.safety.controls_allowed


# --- exhaustive sweeps ----------------------------------------------------------------------

@pytest.mark.parametrize("engaged", [True, False])
def test_accel_command_raw_sweep(engaged):
  h = Harness().engage() if engaged else Harness()
  for raw in range(-1024, 1024):
    dat = raw_acc_frame(raw, -30000)
    expected = (-350 <= raw <= 200) if engaged else raw == 0
    assert h.safety.tx_hook(0x1DF, dat, 1, h.t_us) == expected, raw


@pytest.mark.slow
@pytest.mark.parametrize("engaged", [True, False])
def test_gas_command_raw_sweep(engaged):
  h = Harness().engage() if engaged else Harness()
  for raw in range(-32768, 32768):
    dat = raw_acc_frame(0, raw)
    expected = (0 <= raw <= 2000 or raw == -30000) if engaged else raw == -30000
    assert h.safety.tx_hook(0x1DF, dat, 1, h.t_us) == expected, raw


# --- property: nothing outside the rules reaches the bus -----------------------------------

ENGAGED = Harness().engage()


@settings(max_examples=3000, deadline=None)
@given(addr=st.one_of(st.sampled_from(sorted(TX_ALLOWED)), st.integers(0, 0x1FFFFFFF)),
       dat=st.binary(min_size=0, max_size=8), bus=st.integers(0, 3), engaged=st.booleans())
def test_property_no_frame_outside_allowlist_or_bounds(addr, dat, bus, engaged):
  s = ENGAGED.safety if engaged else make_safety(SafetyMode.HONDA_BOSCH_LONG)
  if engaged:
    s.controls_allowed = True
  if s.tx_hook(addr, dat, bus, ENGAGED.t_us):
    assert bus == 1 and addr in TX_ALLOWED
    if addr == 0x1DF:
      assert len(dat) == 8
      x = int.from_bytes(dat, "big")
      accel = (x >> 29) & 0x7FF
      accel -= 2048 if accel >= 1024 else 0
      gas = (x >> 48) & 0xFFFF
      gas -= 65536 if gas >= 32768 else 0
      if s.controls_allowed and not s.gas_pressed:
        assert -350 <= accel <= 200 and (0 <= gas <= 2000 or gas == -30000)
      else:
        assert accel == 0 and gas == -30000
    if addr == 0x18DAB0F1:
      assert dat == TESTER_PRESENT


def test_no_output_and_elm327_modes():
  s = make_safety(SafetyMode.NO_OUTPUT)
  assert not s.tx_hook(0x1DF, bytes(8), 1, 0)
  e = make_safety("elm327")
  assert e.tx_hook(0x18DAB0F1, bytes.fromhex("0328830300000000"), 1, 0)
  assert not e.tx_hook(0x1DF, bytes(8), 1, 0)
  a = make_safety(SafetyMode.ALL_OUTPUT)
  assert a.tx_hook(0x123, bytes(8), 0, 0)
  with pytest.raises(ValueError, match="unknown safety mode"):
    make_safety("honda_nidec")
