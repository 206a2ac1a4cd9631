"""DBC loading (by name from opendbc/dbc or by path) and the compiled message/signal layout.

Files from the real opendbc project have quirks cantools rejects; each is accepted with a
DBCWarning naming file and line, as the real opendbc parser accepts them:
  * `CM_ SG_ <id> "..."` without a signal name (read as a message comment),
  * 29-bit ids (> 0x7FF) written without the extended flag 0x80000000,
  * `VAL_` tables for a signal or message the file does not define (ignored),
  * overlapping signals in one message (several Toyota DBCs): each decodes its own bits, the packer
    writes them in the order given, so the later value wins where they share bits.
A truly broken layout stays a DBCError: a signal that does not fit in its message, a signal of
length 0, two signals of one name. Every DBCError reads "<file>:<line>: <problem>", the line being
the offending signal's own (or its message's) definition.
"""
from __future__ import annotations

import difflib
import re
import warnings
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import cantools
import numpy as np
from cantools.database.can import Database

from opendbc.can.checksums import ChecksumFn, checksum_for
from opendbc.can.compiled import _can

DBC_PATH = Path(__file__).resolve().parents[1] / "dbc"
EXTENDED_FLAG = 0x80000000


class DBCError(ValueError):
  """A DBC file that cannot be used; the message names file, line and problem."""


class DBCWarning(UserWarning):
  """A known opendbc quirk was accepted."""


def quantize(x, factor: float, offset: float):
  """SignalSpec.quantize's arithmetic as a pure function (scalars or arrays; the batch engine's kernel compiles
  it): half-up to the raw integer, then decoded."""
  return np.floor((x - offset) / factor + 0.5) * factor + offset


@dataclass(frozen=True)
class SignalSpec:
  name: str
  start_bit: int       # DBC notation
  size: int
  is_little_endian: bool
  is_signed: bool
  factor: float
  offset: float
  minimum: float | None
  maximum: float | None
  shift: int           # position of the lsb in the frame read as one integer (big- or little-endian)
  mask: int
  integer_scaling: bool = False   # the DBC writes factor and offset as integers (cantools decodes to int)

  @cached_property
  def has_range(self) -> bool:
    return self.minimum is not None and self.maximum is not None and (self.minimum != 0 or self.maximum != 0)

  def raw(self, dat: bytes) -> int:
    """This signal's raw integer in a frame (sign-extended when signed), by the compiled core."""
    return _can.get_raw(dat, self.start_bit, self.size, self.is_little_endian, self.is_signed)

  def quantize(self, x):
    """What a value becomes on the bus: packed as CANPacker packs it (half-up to the raw integer,
    floor((x - offset) / factor + 0.5)) and decoded as CANParser decodes it (raw * factor + offset), for a
    scalar or a NumPy array, with the compiled core's arithmetic. The caller keeps x within the signal's
    range (the packer raises outside it)."""
    return quantize(x, self.factor, self.offset)

  def bits(self) -> list[tuple[int, int]]:
    """(byte, bit) of every bit, lsb of the byte = 0, from the signal's msb to its lsb."""
    if self.is_little_endian:
      return [divmod(b, 8) for b in range(self.start_bit + self.size - 1, self.start_bit - 1, -1)]
    first = (self.start_bit // 8) * 8 + 7 - self.start_bit % 8   # index in the frame as one bit string
    return [(i // 8, 7 - i % 8) for i in range(first, first + self.size)]


@dataclass
class MessageSpec:
  name: str
  address: int         # without the extended flag
  size: int            # bytes
  signals: dict[str, SignalSpec] = field(default_factory=dict)
  counter: SignalSpec | None = None
  checksum: SignalSpec | None = None
  frequency_hz: float = 0.0  # from GenMsgCycleTime when present
  index: int = -1      # position in its DBC's compiled layout

  def signal(self, name: str) -> SignalSpec:
    try:
      return self.signals[name]
    except KeyError:
      raise KeyError(_unknown("signal", name, self.signals, f"in message {self.name}")) from None


@dataclass
class DBC:
  name: str
  path: Path
  messages: dict[str, MessageSpec]
  by_address: dict[int, MessageSpec]
  database: Database   # the cantools database, for tools that want it

  def message(self, name_or_address: str | int) -> MessageSpec:
    if isinstance(name_or_address, str):
      try:
        return self.messages[name_or_address]
      except KeyError:
        raise KeyError(_unknown("message", name_or_address, self.messages, f"in {self.name}")) from None
    if isinstance(name_or_address, bool) or not hasattr(name_or_address, "__index__"):
      raise TypeError(f"message {name_or_address!r}: expected a message name (str) or address (int), "
                      f"got {type(name_or_address).__name__}")
    try:
      return self.by_address[int(name_or_address)]
    except KeyError:
      raise KeyError(f"unknown message address {name_or_address:#x} in {self.name}") from None

  @cached_property
  def layout(self) -> _can.Layout:
    """The compiled layout of `messages` (in order: MessageSpec.index), for the packer and parser."""
    return build_layout(self.messages.values(), checksum_for(self.name))


def build_layout(messages, checksum: ChecksumFn | None) -> _can.Layout:
  def sig(s: SignalSpec) -> tuple:
    lo, hi = (s.minimum, s.maximum) if s.has_range else (None, None)
    return (s.name, s.start_bit, s.size, s.is_little_endian, s.is_signed, s.factor, s.offset, lo, hi,
            s.integer_scaling)

  def index(m: MessageSpec, s: SignalSpec | None) -> int:
    return -1 if s is None else list(m.signals).index(s.name)

  return _can.Layout([(m.name, m.address, m.size, [sig(s) for s in m.signals.values()], index(m, m.counter),
                       index(m, m.checksum)) for m in messages], checksum)


def _unknown(kind: str, name: str, known, where: str) -> str:
  close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.5)
  hint = f"; did you mean {', '.join(close)}?" if close else ""
  return f"unknown {kind} {name!r} {where}{hint}"


def integer_scaling(sig) -> bool:
  """cantools decodes a signal to int where the DBC writes its factor and offset as integers."""
  return isinstance(sig.scale, int) and isinstance(sig.offset, int)


def signal_spec(sig, size_bytes: int) -> SignalSpec:
  """Our SignalSpec of a cantools signal in a message of size_bytes."""
  if sig.is_float:
    raise DBCError(f"signal {sig.name}: float signals are not supported")
  if sig.byte_order == "little_endian":
    shift = sig.start
  else:
    msb = (size_bytes - 1 - sig.start // 8) * 8 + sig.start % 8
    shift = msb - (sig.length - 1)
  return SignalSpec(sig.name, sig.start, sig.length, sig.byte_order == "little_endian", sig.is_signed,
                    float(sig.scale), float(sig.offset), sig.minimum, sig.maximum, shift, (1 << sig.length) - 1,
                    integer_scaling(sig))


def message_spec(m) -> MessageSpec:
  spec = MessageSpec(m.name, m.frame_id, m.length)
  for s in m.signals:
    spec.signals[s.name] = signal_spec(s, m.length)
  spec.counter = spec.signals.get("COUNTER")
  spec.checksum = spec.signals.get("CHECKSUM")
  if m.cycle_time:
    spec.frequency_hz = 1000.0 / m.cycle_time
  return spec


def compile_database(db: Database, name: str, path: Path) -> DBC:
  messages: dict[str, MessageSpec] = {}
  for m in db.messages:
    if m.is_multiplexed():
      continue  # the packer/parser serve the fixed-layout car messages; bulk decode handles mux
    spec = message_spec(m)
    spec.index = len(messages)
    messages[m.name] = spec
  return DBC(name, path, messages, {m.address: m for m in messages.values()}, db)


# ------------------------------------------------------------------ where things are defined

_BO = re.compile(r"BO_\s+(\d+)\s+(\w+)\s*:")
_SG = re.compile(r"SG_\s+(\w+)\s")
_VAL = re.compile(r"VAL_\s+(\d+)\s+(\w+)")


@dataclass
class _Lines:
  """Line numbers (1-based) of message and signal definitions in the text cantools reads."""
  messages: dict[str, int] = field(default_factory=dict)
  signals: dict[tuple[str, str], list[int]] = field(default_factory=dict)   # every definition of a name
  names_by_id: dict[int, str] = field(default_factory=dict)

  @classmethod
  def scan(cls, text: str) -> _Lines:
    out, current = cls(), None
    for n, line in enumerate(text.splitlines(), 1):
      s = line.lstrip()
      if s.startswith("BO_ "):
        m = _BO.match(s)
        current = m.group(2) if m else None
        if m:
          out.messages.setdefault(current, n)
          out.names_by_id[int(m.group(1))] = current
      elif s.startswith("SG_ "):
        m = _SG.match(s)
        if m and current is not None:
          out.signals.setdefault((current, m.group(1)), []).append(n)
      elif s:
        current = None   # any other statement ends the message's signal list
    return out

  def signal(self, message: str, signal: str, nth: int = 0) -> int:
    lines = self.signals.get((message, signal))
    if lines:
      return lines[min(nth, len(lines) - 1)]
    return self.messages.get(message, 1)


# ------------------------------------------------------------------ quirks, layout checks and errors

_CM_SG_NO_SIGNAL = re.compile(r'CM_\s+SG_\s+(\d+)\s+"')
_BO_DEF = re.compile(r"^BO_\s+(\d+)\s+(\w+)\s*:", re.M)
_ID_REFS = re.compile(r"\b(BO_|SG_|VAL_|SIG_VALTYPE_|BO_TX_BU_|SG_MUL_VAL_)(\s+)(\d+)\b")
_VAL_LINE = re.compile(r"^VAL_\s+(\d+)\s+(\w+)[^\n]*", re.M)


def _line_of(text: str, pos: int) -> int:
  return text.count("\n", 0, pos) + 1


def _warn(path: Path, line: int, msg: str) -> None:
  warnings.warn(f"{path}:{line}: {msg}", DBCWarning, stacklevel=5)


def _fix_quirks(text: str, path: Path) -> str:
  """The text cantools can read; every line keeps its number."""
  for m in _CM_SG_NO_SIGNAL.finditer(text):
    _warn(path, _line_of(text, m.start()), f"CM_ SG_ {m.group(1)} has no signal name (opendbc quirk); "
          "read as a message comment")
  text = _CM_SG_NO_SIGNAL.sub(r'CM_ BO_ \1 "', text)

  bare_29bit = set()
  for m in _BO_DEF.finditer(text):
    frame_id = int(m.group(1))
    if 0x7FF < frame_id < EXTENDED_FLAG:
      bare_29bit.add(frame_id)
      _warn(path, _line_of(text, m.start()), f"message {m.group(2)} has 29-bit id {frame_id:#x} without the "
            "extended flag (opendbc quirk); read as extended")
  if bare_29bit:
    def flag(m: re.Match) -> str:
      frame_id = int(m.group(3))
      return f"{m.group(1)}{m.group(2)}{frame_id | EXTENDED_FLAG if frame_id in bare_29bit else frame_id}"
    text = _ID_REFS.sub(flag, text)

  lines = _Lines.scan(text)
  known = set(lines.signals)

  def drop_unused(m: re.Match) -> str:
    msg = lines.names_by_id.get(int(m.group(1)))
    if msg is not None and (msg, m.group(2)) in known:
      return m.group(0)
    what = f"signal {m.group(2)} of message {msg}" if msg else f"message id {int(m.group(1)) & ~EXTENDED_FLAG:#x}"
    _warn(path, _line_of(text, m.start()), f"VAL_ for {what}, which the file does not define (opendbc quirk); "
          "ignored")
    return ""
  return _VAL_LINE.sub(drop_unused, text)


def _check_layout(db: Database, lines: _Lines, path: Path) -> None:
  """Signals past their message's end are errors; overlapping ones are accepted with a warning."""
  for m in db.messages:
    masks: list[tuple[object, int, int]] = []
    seen: dict[str, int] = {}
    for s in m.signals:
      nth = seen[s.name] = seen.get(s.name, -1) + 1
      line = lines.signal(m.name, s.name, nth)
      if nth:
        raise DBCError(f"{path}:{line}: signal {s.name} is defined twice in message {m.name}")
      spec = signal_spec(s, m.length) if not s.is_float else None
      if spec is None:
        raise DBCError(f"{path}:{line}: signal {s.name}: float signals are not supported")
      bits = spec.bits()
      if any(byte >= m.length for byte, _ in bits):
        order = "little-endian" if spec.is_little_endian else "big-endian"
        raise DBCError(f"{path}:{line}: signal {s.name} ({s.start}|{s.length}, {order}) does not fit in "
                       f"message {m.name} ({m.length} bytes)")
      mask = sum(1 << (byte * 8 + bit) for byte, bit in bits)
      for other, other_line, other_mask in masks:
        if mask & other_mask and not _exclusive(s, other):
          (first, _), (second, at) = sorted([(other.name, other_line), (s.name, line)], key=lambda x: x[1])
          _warn(path, at, f"signals {second} and {first} overlap in message {m.name} (accepted as the real opendbc "
                "parser does: each decodes its own bits; packed together, the later value wins)")
      masks.append((s, line, mask))


def _exclusive(a, b) -> bool:
  """Two multiplexed signals of different multiplexer values never share a frame."""
  return (bool(a.multiplexer_ids) and bool(b.multiplexer_ids) and a.multiplexer_signal == b.multiplexer_signal
          and not set(a.multiplexer_ids) & set(b.multiplexer_ids))


def _locate_error(lines: _Lines, err: Exception) -> tuple[int, str]:
  """Best line number and message for a cantools error."""
  line = getattr(err, "line", None)
  msg = str(err)
  if line:
    return line, msg
  m = re.search(r"line (\d+)", msg)
  if m:
    return int(m.group(1)), msg
  # Semantic errors name a signal and its message: point at the signal's definition, else the message's.
  names = re.findall(r"\b\w+\b", msg)
  for msg_name in (n for n in names if n in lines.messages):
    for sig_name in names:
      if (msg_name, sig_name) in lines.signals:
        return lines.signal(msg_name, sig_name), msg
    return lines.messages[msg_name], msg
  return 1, msg


def load_dbc_text(text: str, path: Path) -> Database:
  text = _fix_quirks(text, path)
  lines = _Lines.scan(text)
  try:
    # strict=False: overlaps and fit are checked by _check_layout, with the signal's own line
    db = cantools.database.load_string(text, database_format="dbc", strict=False)
  except Exception as e:  # cantools wraps parse and layout errors in several types
    inner = e.__cause__ or e
    line, msg = _locate_error(lines, inner)
    msg = msg.replace('DBC: "', "").rstrip('"')
    raise DBCError(f"{path}:{line}: {msg}") from None
  _check_layout(db, lines, path)
  return db


def resolve_dbc_path(name_or_path: str | Path) -> Path:
  p = Path(name_or_path)
  if p.suffix == ".dbc" and p.exists():
    return p.resolve()
  candidate = DBC_PATH / f"{p.name.removesuffix('.dbc')}.dbc"
  if candidate.exists():
    return candidate
  if p.exists():
    return p.resolve()
  known = sorted(f.stem for f in DBC_PATH.glob("*.dbc"))
  close = difflib.get_close_matches(str(name_or_path), known, n=3, cutoff=0.4)
  hint = f"; did you mean {', '.join(close)}?" if close else ""
  raise FileNotFoundError(f"no DBC named {str(name_or_path)!r} in {DBC_PATH} and no such file{hint}")


@lru_cache(maxsize=64)
def _load_cached(path: Path) -> DBC:
  text = path.read_text(encoding="utf-8", errors="replace")
  return compile_database(load_dbc_text(text, path), path.stem, path)


def load_dbc(name_or_path: str | Path) -> DBC:
  """A DBC by name (from opendbc/dbc) or by path; compiled once per process."""
  return _load_cached(resolve_dbc_path(name_or_path))
