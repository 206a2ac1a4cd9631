"""Panda over real python-can buses: virtual (one process) and udp_multicast (several processes)."""
import random
import time

import can
import pytest

from panda_shim.panda import CanPort, Panda, udp_multicast_channels
from panda_shim.safety import HONDA_PARAM_BOSCH_LONG, SafetyMode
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
    # SILENT at boot, as the firmware: nothing gets out
    assert panda.can_send_many([(0x1DF, bytes(8), 1)]) == 0
    assert car[1].recv(0.05) is None
    assert panda.health().tx_blocked == 1 and panda.health().safety_mode == "silent"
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
    panda.set_safety_mode(SafetyMode.HONDA_BOSCH, HONDA_PARAM_BOSCH_LONG)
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


def test_forwarding_between_the_harness_halves_on_virtual_buses():
  """--forward: bus 0 <-> bus 2 through the Honda fwd hook; our own TX ids and the powertrain are not
  forwarded; without it, nothing is."""
  for forwarding in (True, False):
    chans = _virtual_channels()
    panda = Panda("virtual", chans, forwarding=forwarding)
    car = {b: can.Bus(interface="virtual", channel=ch) for b, ch in chans.items()}
    try:
      panda.set_safety_mode(SafetyMode.HONDA_BOSCH, HONDA_PARAM_BOSCH_LONG)
      for bus, addr in [(0, 0x123), (2, 0x456), (0, 0x1DF), (2, 0x30C), (1, 0x158)]:
        car[bus].send(can.Message(arbitration_id=addr, data=b"\x01\x02", is_extended_id=False))
      panda.can_recv()
      got = {b: [] for b in car}
      for b, bus in car.items():
        while (m := bus.recv(0.05)) is not None:
          got[b].append(m.arbitration_id)
      expected = {0: [0x456], 1: [], 2: [0x123]} if forwarding else {0: [], 1: [], 2: []}
      assert got == expected, forwarding
      assert panda.health().forwarded == (2 if forwarding else 0)
    finally:
      panda.close()
      for b in car.values():
        b.shutdown()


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


def test_udp_multicast_panda_is_pollable_and_stamps_the_kernel_receive_time(mcast_channels):
  """pandad's real-time loop waits on the CAN sockets and times can-to-can from the kernel's receive stamp
  of a batch's earliest car frame (time.time() clock): the stamp lies between the send and the read, and
  is the earliest frame's, not the read's; the virtual bus cannot be polled (pandad keeps its clock)."""
  import select
  panda = Panda(buses={b: {"interface": "udp_multicast", "channel": ch} for b, ch in mcast_channels.items()})
  car = {b: CanPort("udp_multicast", mcast_channels[b]) for b in (0, 1)}
  try:
    fds = panda.rx_fds()
    assert len(fds) == 3 and select.select(fds, [], [], 0)[0] == []
    time.sleep(0.1)
    before = time.time()
    car[1].send(0x158, bytes(8))
    assert select.select(fds, [], [], 1.0)[0], "a frame wakes a poll on the ports"
    time.sleep(0.05)
    car[0].send(0x500, bytes(8))   # 50 ms later, on another bus
    time.sleep(0.05)
    frames = panda.can_recv()
    after = time.time()
    assert sorted((a, b) for a, _, b in frames) == [(0x158, 1), (0x500, 0)]
    assert before <= panda.rx_first_timestamp < after - 0.04   # the first frame's stamp, not the second's
    assert panda.can_recv() == [] and panda.rx_first_timestamp is None
  finally:
    panda.close()
    for port in car.values():
      port.shutdown()
  virtual = Panda("virtual", _virtual_channels())
  try:
    assert virtual.rx_fds() == []
  finally:
    virtual.close()


def test_pandad_process_over_udp_multicast(py_env, mcast_channels):
  pandad_roundtrip("udp_multicast", mcast_channels, py_env)


@pytest.mark.slow
def test_pandad_forwards_over_udp_multicast(py_env, mcast_channels):
  pandad_roundtrip("udp_multicast", mcast_channels, py_env, forward=True)


@pytest.mark.slow
def test_pandad_buses_from_a_can_conf(py_env, mcast_channels, tmp_path):
  """Every panda bus from python-can's own configuration: a can.conf with one context per bus."""
  conf = tmp_path / "can.conf"
  names = {0: "radar", 1: "powertrain", 2: "camera"}
  conf.write_text("[default]\ninterface = udp_multicast\n\n" +
                  "".join(f"[{names[b]}]\nchannel = {ch}\n\n" for b, ch in mcast_channels.items()))
  args = ["--can-config", str(conf)] + [x for b, n in names.items() for x in ("--can-context", f"{b}={n}")]
  pandad_roundtrip("udp_multicast", mcast_channels, py_env, bus_args=args)
