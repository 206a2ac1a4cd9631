"""Checksum families, chosen by DBC name as opendbc does. Add a make: one function, one table row."""
from __future__ import annotations

from collections.abc import Callable

ChecksumFn = Callable[[int, bytes], int]


def honda_checksum(address: int, dat: bytes) -> int:
  """4 bits: every nibble of the address and of the data, except only the high nibble of the
  last byte (the low nibble holds the checksum); (8 - sum) & 0xF, +3 for 29-bit ids."""
  s = 0
  extended = address > 0x7FF
  addr = address
  while addr:
    s += addr & 0xF
    addr >>= 4
  last = len(dat) - 1
  for i, b in enumerate(dat):
    if i == last:
      b >>= 4
    s += (b & 0xF) + (b >> 4)
  s = 8 - s
  if extended:
    s += 3
  return s & 0xF


def toyota_checksum(address: int, dat: bytes) -> int:
  """8 bits in the last byte: length + address bytes + every data byte but the last."""
  s = len(dat)
  addr = address
  while addr:
    s += addr & 0xFF
    addr >>= 8
  s += sum(dat[:-1])
  return s & 0xFF


# DBC name prefix -> checksum over the frame with its checksum field zeroed.
CHECKSUM_FAMILIES: list[tuple[str, ChecksumFn]] = [
  ("honda_", honda_checksum),
  ("acura_", honda_checksum),
  ("longpilot_radar", honda_checksum),
  ("toyota_", toyota_checksum),
  ("lexus_", toyota_checksum),
]


def checksum_for(dbc_name: str) -> ChecksumFn | None:
  for prefix, fn in CHECKSUM_FAMILIES:
    if dbc_name.startswith(prefix):
      return fn
  return None
