"""Panda over real python-can buses: virtual (one process) and udp_multicast (several processes)."""
import random
import time

import can
import pytest

from panda_shim.panda import CanPort, Panda, udp_multicast_channels
from panda_shim.safety import SafetyMode
from selfdrive.car.honda.values import CruiseButtons
from tests.panda.roundtrip import pandad_roundtrip
from tests.panda.safety_harness import Harness
from tools.sim.civic_can import CarInputs, CivicCanEmitter


def _virtual_channels():
  tag = random.randrange(1 << 30)
  return {b: f"lp-test-{tag}-{b}" for b in (0, 1, 2)}


def test_frames_both_ways_and_safety_on_virtual_bus():
  chans = _virtual_channels()
  panda = Panda("virtual", chans)
  car = {b: can.Bus(interface="virtual", channel=ch) for b, ch in chans.items()}
  try:
    car[1].send(can.Message(arbitration_id=0x158, data=bytes(8), is_extended_id=False))
    car[0].send(can.Message(arbitration_id=0x500, data=bytes(8), is_extended_id=False))
    frames = panda.can_recv()
    assert sorted((a, b) for a, _, b in frames) == [(0x158, 1), (0x500, 0)]
    # default NO_OUTPUT: nothing gets out
    assert panda.can_send_many([(0x1DF, bytes(8), 1)]) == 0
    assert car[1].recv(0.05) is None
    assert panda.health().tx_blocked == 1 and panda.health().safety_mode == "NO_OUTPUT"
    # ALL_OUTPUT (debug, explicit): out it goes, and the host sees its echo with bus + 128
    panda.set_safety_mode(SafetyMode.ALL_OUTPUT)
    panda.can_send(0x123, b"\x01\x02", 2)
    msg = car[2].recv(0.5)
    assert msg.arbitration_id == 0x123 and bytes(msg.data) == b"\x01\x02"
    assert (0x123, b"\x01\x02", 130) in panda.can_recv()
  finally:
    panda.close()
    for b in car.values():
      b.shutdown()


def test_honda_safety_on_virtual_bus_engage_and_bounds():
  chans = _virtual_channels()
  t = [0.0]
  panda = Panda("virtual", chans, clock=lambda: t[0])
  car = CanPort("virtual", chans[1])
  try:
    panda.set_safety_mode(SafetyMode.HONDA_BOSCH_LONG)
    emit, h = CivicCanEmitter(), Harness()
    inputs = CarInputs(v=20.0)
    for frame in range(150):
      inputs.buttons = CruiseButtons.DECEL_SET if 120 <= frame < 128 else CruiseButtons.NONE
      for addr, dat, _ in emit.frames(frame, inputs):
        car.send(addr, dat)
      t[0] = frame * 0.01
      panda.send_heartbeat()
      panda.can_recv()
    assert panda.health().controls_allowed
    assert panda.can_send_many([h.acc_frame(-1.5), h.acc_frame(-4.0 + 0.5)]) == 2
    blocked = panda.health().tx_blocked
    from tests.panda.safety_harness import raw_acc_frame
    assert panda.can_send_many([(0x1DF, raw_acc_frame(-351, -30000), 1), (0x7FF, bytes(8), 1)]) == 0
    assert panda.health().tx_blocked == blocked + 2
    got = []
    while (m := car.recv(0.1)) is not None:
      got.append(m)
    assert [m.arbitration_id for m in got] == [0x1DF, 0x1DF]   # only the two allowed frames reached the car
  finally:
    panda.close()
    car.shutdown()


@pytest.fixture
def mcast_channels():
  return udp_multicast_channels(random.randrange(44000, 60000, 10))


def test_udp_multicast_port_drops_own_frames(mcast_channels):
  a, b = CanPort("udp_multicast", mcast_channels[1]), CanPort("udp_multicast", mcast_channels[1])
  other_bus = CanPort("udp_multicast", mcast_channels[0])
  try:
    time.sleep(0.1)
    a.send(0x1DF, b"\x01")
    got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x1DF
    assert a.recv(0.2) is None           # no echo of our own frame
    assert other_bus.recv(0.2) is None   # and no leak to another panda bus
  finally:
    for p in (a, b, other_bus):
      p.shutdown()


def test_pandad_process_over_udp_multicast(py_env, mcast_channels):
  pandad_roundtrip("udp_multicast", mcast_channels, py_env)
