"""PandaCore: what a panda does between the host and the car, without any bus.

Every frame from the car goes through the safety model's rx_hook; every frame from the host goes
through tx_hook and is counted and dropped when blocked. Sent frames echo back to the host with
src = bus + 128, as a panda reports its own TX. The python-can Panda and the lockstep MemoryPanda
both put their bus I/O around this one object.
"""
from __future__ import annotations

from dataclasses import dataclass

from panda_shim.safety import SafetyMode, SafetyModel, make_safety

TX_ECHO_OFFSET = 128


@dataclass
class Health:
  safety_mode: str
  controls_allowed: bool
  tx_blocked: int
  tx_sent: int
  rx_invalid: int
  rx_count: int
  heartbeat_lost: bool
  relay_malfunction: bool
  bus_errors: int
  gas_pressed: bool
  brake_pressed: bool


class PandaCore:
  def __init__(self):
    self.safety: SafetyModel = make_safety(SafetyMode.NO_OUTPUT)
    self.bus_errors = 0
    self.tx_sent = 0

  def set_safety_mode(self, mode: SafetyMode | int | str, param: int = 0) -> None:
    self.safety = make_safety(mode, param)

  def heartbeat(self, t_us: int) -> None:
    self.safety.heartbeat(t_us)

  def tick(self, t_us: int) -> None:
    self.safety.tick(t_us)

  def filter_rx(self, frames, t_us: int) -> list[tuple[int, bytes, int]]:
    """Frames from the car: every one is passed to the host; rx_hook decides what safety acts on."""
    for addr, dat, bus in frames:
      self.safety.rx_hook(addr, dat, bus, t_us)
    return list(frames)

  def filter_tx(self, frames, t_us: int) -> list[tuple[int, bytes, int]]:
    """Frames from the host that the safety model allows (blocked ones are counted)."""
    allowed = [(a, d, b) for a, d, b in frames if self.safety.tx_hook(a, d, b, t_us)]
    self.tx_sent += len(allowed)
    return allowed

  def health(self) -> Health:
    s = self.safety
    return Health(s.mode.name, bool(s.controls_allowed), s.counters.tx_blocked, self.tx_sent, s.counters.rx_invalid,
                  s.counters.rx_total, bool(s.heartbeat_lost), bool(s.relay_malfunction), self.bus_errors,
                  bool(getattr(s, "gas_pressed", False)), bool(getattr(s, "brake_pressed", False)))
