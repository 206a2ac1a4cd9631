"""CANPacker: physical values -> CAN frame, with COUNTER and CHECKSUM (opendbc's API)."""
from __future__ import annotations

import math

from opendbc.can.checksums import checksum_for
from opendbc.can.dbc import MessageSpec, SignalSpec, load_dbc

_RANGE_TOL = 1e-9


def phys_to_raw(msg: MessageSpec, sig: SignalSpec, value: float) -> int:
  """Round half-up to the signal's raw integer; ValueError when outside its range (never wraps)."""
  v = float(value)
  if not math.isfinite(v):
    raise ValueError(f"{msg.name}.{sig.name}: value {value!r} is not a finite number")
  if sig.has_range:
    tol = abs(sig.factor) * _RANGE_TOL + _RANGE_TOL
    if v < sig.minimum - tol or v > sig.maximum + tol:
      raise ValueError(f"{msg.name}.{sig.name}: value {value} outside its range [{sig.minimum}, {sig.maximum}]")
  raw = math.floor((v - sig.offset) / sig.factor + 0.5)
  lo_raw, hi_raw = sig.raw_bounds
  if not lo_raw <= raw <= hi_raw:
    raise ValueError(f"{msg.name}.{sig.name}: value {value} (raw {raw}) does not fit in {sig.size} "
                     f"{'signed' if sig.is_signed else 'unsigned'} bits [{lo_raw}, {hi_raw}]")
  return raw & sig.mask


def set_raw(dat: int, dat_le: int, sig: SignalSpec, raw: int) -> tuple[int, int]:
  """Place `raw` into the big-endian (dat) or little-endian (dat_le) frame integer."""
  if sig.is_little_endian:
    return dat, (dat_le & ~(sig.mask << sig.shift)) | (raw << sig.shift)
  return (dat & ~(sig.mask << sig.shift)) | (raw << sig.shift), dat_le


def assemble(size: int, dat: int, dat_le: int) -> bytearray:
  out = bytearray(dat.to_bytes(size, "big"))
  if dat_le:
    for i, b in enumerate(dat_le.to_bytes(size, "little")):
      out[i] |= b
  return out


class CANPacker:
  def __init__(self, dbc_name: str):
    self.dbc = load_dbc(dbc_name)
    self.checksum = checksum_for(self.dbc.name)
    self.counters: dict[int, int] = {}

  def make_can_msg(self, name_or_addr: str | int, bus: int, values: dict) -> tuple[int, bytes, int]:
    """(address, data, bus). COUNTER increments per address unless given; CHECKSUM is computed."""
    msg = self.dbc.message(name_or_addr)
    dat = dat_le = 0
    signals = msg.signals
    for name, value in values.items():
      sig = signals.get(name) or msg.signal(name)
      dat, dat_le = set_raw(dat, dat_le, sig, phys_to_raw(msg, sig, value))

    counter = msg.counter
    if counter is not None and "COUNTER" not in values:
      n = self.counters.get(msg.address, 0)
      dat, dat_le = set_raw(dat, dat_le, counter, n)
      self.counters[msg.address] = (n + 1) & counter.mask

    out = assemble(msg.size, dat, dat_le)
    if msg.checksum is not None and self.checksum is not None and "CHECKSUM" not in values:
      out = write_checksum(msg, out, self.checksum(msg.address, bytes(out)))
    return msg.address, bytes(out), bus


def write_checksum(msg: MessageSpec, frame: bytearray, value: int) -> bytearray:
  dat = int.from_bytes(frame, "big")
  sig = msg.checksum
  if sig.is_little_endian:
    le = int.from_bytes(frame, "little")
    le = (le & ~(sig.mask << sig.shift)) | ((value & sig.mask) << sig.shift)
    return bytearray(le.to_bytes(msg.size, "little"))
  dat = (dat & ~(sig.mask << sig.shift)) | ((value & sig.mask) << sig.shift)
  return bytearray(dat.to_bytes(msg.size, "big"))
