"""A panda-like API over python-can, and an in-memory twin for the lockstep simulator.

    p = Panda(interface="socketcan", channels={0: "can0", 1: "can1", 2: "can2"})
    p.set_safety_mode(SafetyMode.HONDA_BOSCH, HONDA_PARAM_BOSCH_LONG)
    p.can_send(0x1DF, dat, 1); frames = p.can_recv(); p.send_heartbeat(engaged=True); p.health()

Any python-can interface works (socketcan on a car or vcan, udp_multicast between processes
without SocketCAN, virtual inside one process); the interface and the bus->channel map are
configuration. Nothing is sent without passing the safety model.
"""
from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable

import can

from panda_shim.can_config import DEFAULT_CHANNELS
from panda_shim.core import TX_ECHO_OFFSET, Health, PandaCore
from panda_shim.safety import SafetyMode

MAX_RECV_PER_CALL = 4096
# Interfaces that deliver a sender's own frames back to it (multicast loopback); python-can's
# receive_own_messages is unsupported there, so ports tag what they send and drop it on receive.
ECHOING_INTERFACES = {"udp_multicast"}
UDP_MULTICAST_GROUP = "239.74.163.2"
_port_ids = itertools.count()


def udp_multicast_channels(base_port: int, group: str = UDP_MULTICAST_GROUP) -> dict[int, str]:
  """One GROUP:PORT channel per panda bus. Each bus needs its own port: the kernel delivers every
  group joined on a port to all sockets bound to that port, so buses sharing a port would leak."""
  return {bus: f"{group}:{base_port + bus}" for bus in (0, 1, 2)}


class CanPort:
  """One python-can bus, without our own transmissions coming back as received frames."""

  def __init__(self, interface: str, channel: str, **kwargs):
    if interface == "udp_multicast" and str(channel).count(":") == 1:  # GROUP:PORT (IPv4)
      channel, port = str(channel).split(":")
      kwargs = {**kwargs, "port": int(port)}
    self.bus = can.Bus(interface=interface, channel=channel, **kwargs)
    self.tag = f"lp-{os.getpid()}-{next(_port_ids)}" if interface in ECHOING_INTERFACES else None

  @classmethod
  def from_config(cls, cfg: dict) -> CanPort:
    """A port from can.Bus keyword arguments (interface, channel, ...)."""
    rest = {k: v for k, v in cfg.items() if k not in ("interface", "channel")}
    return cls(cfg["interface"], cfg["channel"], **rest)

  def send(self, addr: int, dat: bytes) -> None:
    msg = can.Message(arbitration_id=addr, data=dat, is_extended_id=addr > 0x7FF)
    if self.tag is not None:
      msg.channel = self.tag
    self.bus.send(msg)

  def recv(self, timeout: float | None = 0):
    """The next frame from others, or None."""
    while True:
      msg = self.bus.recv(timeout=timeout)
      if msg is None or self.tag is None or msg.channel != self.tag:
        return msg

  def shutdown(self) -> None:
    self.bus.shutdown()


class PandaBase:
  """The panda API both backends share: safety mode, heartbeat, health around one PandaCore.
  Subclasses move the frames: can_send_many (through the safety model) and can_recv."""

  def __init__(self, clock: Callable[[], float], forwarding: bool = False):
    self.core = PandaCore(clock, forwarding)
    self.clock = clock
    self.rx_first_timestamp: float | None = None   # see Panda.can_recv

  def rx_fds(self) -> list[int]:
    """File descriptors that become readable when a frame arrives (none: poll can_recv on a clock)."""
    return []

  def set_safety_mode(self, mode: SafetyMode | int | str, param: int = 0) -> None:
    self.core.set_safety_mode(mode, param)

  def send_heartbeat(self, engaged: bool = True) -> None:
    self.core.heartbeat(engaged)

  def can_send(self, addr: int, dat: bytes, bus: int) -> None:
    self.can_send_many([(addr, dat, bus)])

  def can_send_many(self, frames) -> int:
    raise NotImplementedError

  def can_recv(self) -> list[tuple[int, bytes, int]]:
    raise NotImplementedError

  def health(self) -> Health:
    return self.core.health()

  def close(self) -> None:
    pass


class Panda(PandaBase):
  """`buses`: panda bus -> can.Bus keyword arguments (panda_shim.can_config.resolve_buses), or give
  `interface` and `channels` as before. `forwarding`: the device sits inline (harness between car and
  camera): bus 0 <-> bus 2 are forwarded through the safety mode's fwd hook."""

  def __init__(self, interface: str = "socketcan", channels: dict[int, str] | None = None,
               bus_kwargs: dict | None = None, clock: Callable[[], float] = time.monotonic,
               echo_tx: bool = True, buses: dict[int, dict] | None = None, forwarding: bool = False):
    super().__init__(clock, forwarding)
    if buses is None:
      buses = {n: {**(bus_kwargs or {}), "interface": interface, "channel": ch}
               for n, ch in (channels or DEFAULT_CHANNELS).items()}
    self.bus_configs = buses
    self.echo_tx = echo_tx
    self.buses: dict[int, CanPort] = {}
    try:
      for num, cfg in buses.items():
        self.buses[num] = CanPort.from_config(cfg)
    except BaseException:
      self.close()
      raise
    self._echo: list[tuple[int, bytes, int]] = []

  def _send(self, frames, echo: bool) -> int:
    sent = 0
    for addr, dat, bus in frames:
      target = self.buses.get(bus)
      if target is None:
        self.core.bus_errors += 1
        continue
      try:
        target.send(addr, dat)
        sent += 1
        if echo:
          self._echo.append((addr, dat, bus + TX_ECHO_OFFSET))
      except (can.CanError, OSError):
        self.core.bus_errors += 1
    return sent

  def can_send_many(self, frames) -> int:
    """Send the frames the safety model allows; returns how many went out."""
    self.core.tick()
    return self._send(self.core.filter_tx(frames), self.echo_tx)

  def can_recv(self) -> list[tuple[int, bytes, int]]:
    """Everything received since the last call (non-blocking), with panda bus numbers; frames to
    forward go out on the other half of the harness at once."""
    frames = []
    first = None
    for num, bus in self.buses.items():
      for _ in range(MAX_RECV_PER_CALL):
        try:
          msg = bus.recv(timeout=0)
        except (can.CanError, OSError):
          self.core.bus_errors += 1
          break
        if msg is None:
          break
        if msg.is_error_frame:
          self.core.bus_errors += 1
          continue
        frames.append((msg.arbitration_id, bytes(msg.data), num))
        if msg.timestamp and (first is None or msg.timestamp < first):
          first = msg.timestamp
    # the kernel's receive time (time.time() clock) of the earliest frame of this call, None without one
    self.rx_first_timestamp = first
    out = self.core.filter_rx(frames)
    self._send(self.core.forward(out), echo=False)
    self.core.tick()
    echo, self._echo = self._echo, []
    return out + echo

  def rx_fds(self) -> list[int]:
    fds = []
    for port in self.buses.values():
      try:
        fds.append(port.bus.fileno())
      except NotImplementedError:   # e.g. python-can's virtual bus: pandad polls it on its clock
        return []
    return fds

  def close(self) -> None:
    for bus in self.buses.values():
      bus.shutdown()
    self.buses = {}


class MemoryPanda(PandaBase):
  """The same API over in-memory frame lists: the lockstep simulator's panda (no python-can
  overhead per frame; the safety path is the very same PandaCore). Frames delivered are stamped with
  the clock's time of delivery, as a panda's CAN core would."""

  def __init__(self, clock: Callable[[], float], forwarding: bool = False):
    super().__init__(clock, forwarding)
    self.rx_queue: list[tuple[int, tuple[int, bytes, int]]] = []
    self.tx_queue: list[tuple[int, bytes, int]] = []

  def can_send_many(self, frames) -> int:
    self.core.tick()
    allowed = self.core.filter_tx(frames)
    self.tx_queue.extend(allowed)
    return len(allowed)

  def can_recv(self) -> list[tuple[int, bytes, int]]:
    queued, self.rx_queue = self.rx_queue, []
    out = []
    for t_us, frames in queued:
      out += self.core.filter_rx(frames, t_us)
    self.tx_queue.extend(self.core.forward(out))
    self.core.tick()
    return out

  def deliver(self, frames) -> None:
    """Frames arriving from the car (now)."""
    self.rx_queue.append((self.core.now_us(), list(frames)))

  def take_tx(self) -> list[tuple[int, bytes, int]]:
    """Frames the panda put on the car's bus since the last call."""
    out, self.tx_queue = self.tx_queue, []
    return out
