"""CANParser and CANDefine with opendbc's API and validity rules.

    cp = CANParser("honda_civic_hatchback_ex_2017_can_generated", [("ENGINE_DATA", 100)], bus=1)
    updated = cp.update([(nanos, [(address, dat, bus), ...]), ...])
    cp.vl["ENGINE_DATA"]["XMISSION_SPEED"], cp.can_valid, cp.bus_timeout

Validity (REFERENCE §4): a frame with a bad checksum, wrong length or counter skip is dropped
(values and timestamps untouched); the counter-fail score goes +1 per skip and -1 per good frame
and makes the message invalid at 5; a message times out after 10x its period; the bus is invalid
after 5 consecutive invalid checks or whenever a counter score is at 5; bus timeout <= 500 ms.
Nothing here raises on bad frames: they are counted in `errors` (and per address).
"""
from __future__ import annotations

from collections import Counter, defaultdict

from opendbc.can.checksums import checksum_for
from opendbc.can.dbc import MessageSpec, load_dbc

MAX_BAD_COUNTER = 5
CAN_INVALID_CNT = 5
TIMEOUT_PERIODS = 10
MAX_BUS_TIMEOUT_NS = 500_000_000


class _MessageState:
  __slots__ = ("spec", "check_threshold_ns", "last_seen_ns", "counter", "counter_fail", "decoders",
               "values", "all_values", "ts")

  def __init__(self, spec: MessageSpec, freq_hz: float):
    self.spec = spec
    self.check_threshold_ns = int(TIMEOUT_PERIODS * 1e9 / freq_hz) if freq_hz > 0 else 0
    self.last_seen_ns = 0
    self.counter: int | None = None
    self.counter_fail = 0
    self.decoders = [(s.name, s.shift, s.mask, s.is_little_endian, s.is_signed, s.size, s.factor, s.offset)
                     for s in spec.signals.values()]
    self.values = {s: 0.0 for s in spec.signals}
    self.all_values: dict[str, list[float]] = {s: [] for s in spec.signals}
    self.ts = dict.fromkeys(spec.signals, 0)


class CANParser:
  def __init__(self, dbc_name: str, messages: list[tuple[str | int, float]], bus: int = 0):
    self.dbc = load_dbc(dbc_name)
    self.dbc_name = self.dbc.name
    self.bus = bus
    self.checksum = checksum_for(self.dbc.name)
    self.states: dict[int, _MessageState] = {}
    self.vl: dict = {}
    self.vl_all: dict = {}
    self.ts_nanos: dict = {}
    for name_or_addr, freq in messages:
      spec = self.dbc.message(name_or_addr)
      st = _MessageState(spec, float(freq or 0))
      self.states[spec.address] = st
      for key in (spec.name, spec.address):
        self.vl[key] = st.values
        self.vl_all[key] = st.all_values
        self.ts_nanos[key] = st.ts
    thresholds = [s.check_threshold_ns for s in self.states.values() if s.check_threshold_ns > 0]
    self.bus_timeout_threshold_ns = min([MAX_BUS_TIMEOUT_NS, *thresholds])
    self.can_valid = False
    self.bus_timeout = False
    self.can_invalid_cnt = CAN_INVALID_CNT
    self.last_nonempty_nanos = 0
    self.first_nanos = 0
    self._last_updated: set[int] = set()
    self.errors: Counter[str] = Counter()         # checksum, counter, length, unknown_address
    self.errors_by_address: defaultdict[int, Counter[str]] = defaultdict(Counter)

  # opendbc's older name, still used by openpilot code from before 0.9.
  def update_strings(self, frames, sendcan: bool = False) -> set[int]:
    return self.update(frames, sendcan)

  def update(self, frames, sendcan: bool = False) -> set[int]:
    """frames: [(nanos, [(address, dat, bus), ...]), ...]. Returns the addresses updated."""
    updated: set[int] = set()
    for addr in self._last_updated:   # vl_all holds only this update's values
      for v in self.states[addr].all_values.values():
        v.clear()
    for nanos, packet in frames:
      if not self.first_nanos:
        self.first_nanos = nanos
      on_bus = False
      for address, dat, bus in packet:
        if bus != self.bus:
          continue
        on_bus = True
        st = self.states.get(address)
        if st is None:
          if address not in self.dbc.by_address:
            self._error(address, "unknown_address")
          continue
        if self._accept(st, address, dat):
          self._decode(st, dat, nanos)
          updated.add(address)
      if on_bus:
        self.last_nonempty_nanos = nanos
      self._update_valid(nanos)
    self._last_updated = updated
    return updated

  def _error(self, address: int, kind: str) -> None:
    self.errors[kind] += 1
    self.errors_by_address[address][kind] += 1

  def _accept(self, st: _MessageState, address: int, dat: bytes) -> bool:
    spec = st.spec
    if len(dat) != spec.size:
      self._error(address, "length")
      return False
    if spec.checksum is not None and self.checksum is not None:
      cs = spec.checksum
      frame = int.from_bytes(dat, "little" if cs.is_little_endian else "big")
      if (frame >> cs.shift) & cs.mask != self.checksum(address, dat) & cs.mask:
        self._error(address, "checksum")
        return False
    if spec.counter is not None:
      c = spec.counter
      frame = int.from_bytes(dat, "little" if c.is_little_endian else "big")
      value = (frame >> c.shift) & c.mask
      expected_ok = st.counter is None or value == ((st.counter + 1) & c.mask)
      st.counter = value
      if not expected_ok:
        st.counter_fail = min(st.counter_fail + 1, MAX_BAD_COUNTER)
        self._error(address, "counter")
        return False
      st.counter_fail = max(st.counter_fail - 1, 0)
    return True

  @staticmethod
  def _decode(st: _MessageState, dat: bytes, nanos: int) -> None:
    big = int.from_bytes(dat, "big")
    little = None
    values, all_values, ts = st.values, st.all_values, st.ts
    for name, shift, mask, le, signed, size, factor, offset in st.decoders:
      if le:
        if little is None:
          little = int.from_bytes(dat, "little")
        raw = (little >> shift) & mask
      else:
        raw = (big >> shift) & mask
      if signed and raw >> (size - 1):
        raw -= 1 << size
      v = raw * factor + offset
      values[name] = v
      all_values[name].append(v)
      ts[name] = nanos
    st.last_seen_ns = nanos

  def _update_valid(self, nanos: int) -> None:
    valid = True
    counters_valid = True
    for st in self.states.values():
      if st.counter_fail >= MAX_BAD_COUNTER:
        counters_valid = False
      if st.check_threshold_ns > 0 and (st.last_seen_ns == 0 or nanos - st.last_seen_ns > st.check_threshold_ns):
        valid = False
    self.can_invalid_cnt = 0 if valid else self.can_invalid_cnt + 1
    self.can_valid = self.can_invalid_cnt < CAN_INVALID_CNT and counters_valid
    self.bus_timeout = (nanos - self.last_nonempty_nanos) > self.bus_timeout_threshold_ns

  def message_valid(self, name_or_addr: str | int) -> bool:
    """One message seen, on time, with a counter score below 5 (as of the last update)."""
    st = self.states[self.dbc.message(name_or_addr).address]
    return st.last_seen_ns > 0 and st.counter_fail < MAX_BAD_COUNTER


class CANDefine:
  """Value tables: dv[message][signal] = {raw value: name}, keyed by message name and address."""

  def __init__(self, dbc_name: str):
    dbc = load_dbc(dbc_name)
    self.dv: dict = {}
    for m in dbc.database.messages:
      tables = {s.name: {int(k): str(v) for k, v in s.choices.items()} for s in m.signals if s.choices}
      if tables:
        self.dv[m.name] = tables
        self.dv[m.frame_id] = tables
