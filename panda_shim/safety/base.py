"""Safety model base: the hooks panda runs on every frame, and the shared RX/heartbeat machinery.

    rx_hook(address, data, bus, t_us) -> bool   # False: the frame is invalid (not acted on)
    tx_hook(address, data, bus, t_us) -> bool   # False: blocked, never sent
    fwd_hook(bus, address) -> int               # destination bus, or -1
    tick(t_us)                                  # timeouts: RX lagging, heartbeat
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

HEARTBEAT_TIMEOUT_US = 100_000     # host silent this long: no output
MAX_WRONG_COUNTERS = 5


class SafetyMode(IntEnum):
  NO_OUTPUT = 19        # panda's SAFETY_NOOUTPUT: the default at start
  ELM327 = 3            # diagnostics only (UDS to the radar at start-up)
  HONDA_BOSCH_LONG = 20
  ALL_OUTPUT = 17       # debug only, explicitly opted in


@dataclass
class RxCheck:
  """A message the model requires: checksum, counter and frequency checked on `bus`."""
  address: int
  bus: int
  freq_hz: float
  last_us: int = -1
  counter: int | None = None
  wrong_counters: int = 0
  lagging: bool = True

  @property
  def timeout_us(self) -> int:
    return int(max(10.0 / self.freq_hz, 1.0) * 1e6)


@dataclass
class SafetyCounters:
  tx_blocked: int = 0
  tx_allowed: int = 0
  rx_invalid: int = 0
  rx_total: int = 0
  blocked_by_address: dict = field(default_factory=dict)


class SafetyModel:
  mode = SafetyMode.NO_OUTPUT
  rx_checks: list[RxCheck] = []

  def __init__(self, param: int = 0):
    self.param = param
    self.controls_allowed = False
    self.relay_malfunction = False
    self.heartbeat_lost = False
    self.last_heartbeat_us: int | None = None
    self.counters = SafetyCounters()
    self.rx_checks = [RxCheck(c.address, c.bus, c.freq_hz) for c in type(self).rx_checks]

  # --- host heartbeat -------------------------------------------------------------
  def heartbeat(self, t_us: int) -> None:
    self.last_heartbeat_us = t_us
    self.heartbeat_lost = False

  def tick(self, t_us: int) -> None:
    if self.last_heartbeat_us is None:
      self.last_heartbeat_us = t_us   # as panda at boot: the host's clock starts now
    for c in self.rx_checks:
      c.lagging = c.last_us < 0 or t_us - c.last_us > c.timeout_us
      if c.lagging:
        self.controls_allowed = False
    if self.last_heartbeat_us is not None and t_us - self.last_heartbeat_us > HEARTBEAT_TIMEOUT_US:
      self.heartbeat_lost = True
      self.controls_allowed = False

  # --- hooks ------------------------------------------------------------------------
  def rx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    self.counters.rx_total += 1
    return True

  def tx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    return self._count_tx(address, False)

  def fwd_hook(self, bus: int, address: int) -> int:
    return -1

  def _count_tx(self, address: int, allowed: bool) -> bool:
    if allowed:
      self.counters.tx_allowed += 1
    else:
      self.counters.tx_blocked += 1
      self.counters.blocked_by_address[address] = self.counters.blocked_by_address.get(address, 0) + 1
    return allowed


class NoOutput(SafetyModel):
  """Listens only: every TX is blocked. The mode at start and the fallback."""
  mode = SafetyMode.NO_OUTPUT


class AllOutput(SafetyModel):
  """Debug: every frame passes, forwarding 0 <-> 2. Never chosen implicitly."""
  mode = SafetyMode.ALL_OUTPUT

  def __init__(self, param: int = 0):
    super().__init__(param)
    self.controls_allowed = True

  def tx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    return self._count_tx(address, True)

  def fwd_hook(self, bus: int, address: int) -> int:
    return {0: 2, 2: 0}.get(bus, -1)


class Elm327(SafetyModel):
  """Diagnostics only: ISO-TP/UDS requests to 29-bit physical addresses 0x18DAxxF1 and the
  11-bit OBD range 0x7E0-0x7E7, at most 8 bytes. Used at start-up to silence the radar."""
  mode = SafetyMode.ELM327

  def tx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    ok = len(data) <= 8 and ((address & 0x1FFF00FF) == 0x18DA00F1 or 0x7E0 <= address <= 0x7E7)
    return self._count_tx(address, ok)
