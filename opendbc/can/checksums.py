"""Checksum families, chosen by DBC name as opendbc does. Add a make: one function, one table row."""
from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

ChecksumFn = Callable[[int, bytes], int]
_NIBBLE_SUM = [(b & 0xF) + (b >> 4) for b in range(256)]


@lru_cache(maxsize=4096)
def _address_nibbles(address: int) -> int:
  s = 0
  while address:
    s += address & 0xF
    address >>= 4
  return s


def honda_checksum(address: int, dat: bytes) -> int:
  """4 bits: every nibble of the address and of the data, except only the high nibble of the
  last byte (the low nibble holds the checksum); (8 - sum) & 0xF, +3 for 29-bit ids."""
  if not dat:
    return (8 - _address_nibbles(address) + (3 if address > 0x7FF else 0)) & 0xF
  s = _address_nibbles(address) + sum(map(_NIBBLE_SUM.__getitem__, dat[:-1])) + (dat[-1] >> 4)
  s = 8 - s
  if address > 0x7FF:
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
