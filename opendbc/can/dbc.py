"""DBC loading (by name from opendbc/dbc or by path) and the compiled message/signal layout.

Files from the real opendbc project have two known quirks cantools rejects; both are accepted
with a DBCWarning naming file and line:
  * `CM_ SG_ <id> "..."` without a signal name (read as a message comment),
  * 29-bit ids (> 0x7FF) written without the extended flag 0x80000000.
Anything else malformed raises DBCError("<file>:<line>: <problem>").
"""
from __future__ import annotations

import difflib
import re
import warnings
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import cantools
from cantools.database.can import Database

DBC_PATH = Path(__file__).resolve().parents[1] / "dbc"
EXTENDED_FLAG = 0x80000000


class DBCError(ValueError):
  """A DBC file that cannot be used; the message names file, line and problem."""


class DBCWarning(UserWarning):
  """A known opendbc quirk was accepted."""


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

  @cached_property
  def raw_bounds(self) -> tuple[int, int]:
    if self.is_signed:
      return -(1 << (self.size - 1)), (1 << (self.size - 1)) - 1
    return 0, self.mask

  @cached_property
  def has_range(self) -> bool:
    return self.minimum is not None and self.maximum is not None and (self.minimum != 0 or self.maximum != 0)

  def raw(self, dat: bytes) -> int:
    """This signal's raw integer in a frame (sign-extended when signed)."""
    frame = int.from_bytes(dat, "little" if self.is_little_endian else "big")
    raw = (frame >> self.shift) & self.mask
    if self.is_signed and raw >> (self.size - 1):
      raw -= 1 << self.size
    return raw

  def raw_to_phys(self, raw: int) -> float:
    if self.is_signed and raw >> (self.size - 1):
      raw -= 1 << self.size
    return raw * self.factor + self.offset


@dataclass
class MessageSpec:
  name: str
  address: int         # without the extended flag
  size: int            # bytes
  signals: dict[str, SignalSpec] = field(default_factory=dict)
  counter: SignalSpec | None = None
  checksum: SignalSpec | None = None
  frequency_hz: float = 0.0  # from GenMsgCycleTime when present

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
    try:
      return self.by_address[int(name_or_address)]
    except KeyError:
      raise KeyError(f"unknown message address {name_or_address:#x} in {self.name}") from None


def _unknown(kind: str, name: str, known, where: str) -> str:
  close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.5)
  hint = f"; did you mean {', '.join(close)}?" if close else ""
  return f"unknown {kind} {name!r} {where}{hint}"


def _signal_spec(sig, size_bytes: int) -> SignalSpec:
  if sig.is_float:
    raise DBCError(f"signal {sig.name}: float signals are not supported")
  if sig.byte_order == "little_endian":
    shift = sig.start
  else:
    msb = (size_bytes - 1 - sig.start // 8) * 8 + sig.start % 8
    shift = msb - (sig.length - 1)
  return SignalSpec(sig.name, sig.start, sig.length, sig.byte_order == "little_endian", sig.is_signed,
                    float(sig.scale), float(sig.offset), sig.minimum, sig.maximum, shift, (1 << sig.length) - 1)


def compile_database(db: Database, name: str, path: Path) -> DBC:
  messages: dict[str, MessageSpec] = {}
  for m in db.messages:
    if m.is_multiplexed():
      continue  # the packer/parser serve the fixed-layout car messages; bulk decode handles mux
    spec = MessageSpec(m.name, m.frame_id, m.length)
    for s in m.signals:
      spec.signals[s.name] = _signal_spec(s, m.length)
    spec.counter = spec.signals.get("COUNTER")
    spec.checksum = spec.signals.get("CHECKSUM")
    if m.cycle_time:
      spec.frequency_hz = 1000.0 / m.cycle_time
    messages[m.name] = spec
  return DBC(name, path, messages, {m.address: m for m in messages.values()}, db)


# ------------------------------------------------------------------ quirks and errors

_CM_SG_NO_SIGNAL = re.compile(r'CM_\s+SG_\s+(\d+)\s+"')
_BO_DEF = re.compile(r"^BO_\s+(\d+)\s+(\w+)\s*:", re.M)
_ID_REFS = re.compile(r"\b(BO_|SG_|VAL_|SIG_VALTYPE_|BO_TX_BU_|SG_MUL_VAL_)(\s+)(\d+)\b")


def _line_of(text: str, pos: int) -> int:
  return text.count("\n", 0, pos) + 1


def _fix_quirks(text: str, path: Path) -> str:
  for m in _CM_SG_NO_SIGNAL.finditer(text):
    warnings.warn(f"{path}:{_line_of(text, m.start())}: CM_ SG_ {m.group(1)} has no signal name "
                  "(opendbc quirk); read as a message comment", DBCWarning, stacklevel=4)
  text = _CM_SG_NO_SIGNAL.sub(r'CM_ BO_ \1 "', text)

  bare_29bit = set()
  for m in _BO_DEF.finditer(text):
    frame_id = int(m.group(1))
    if 0x7FF < frame_id < EXTENDED_FLAG:
      bare_29bit.add(frame_id)
      warnings.warn(f"{path}:{_line_of(text, m.start())}: message {m.group(2)} has 29-bit id {frame_id:#x} "
                    "without the extended flag (opendbc quirk); read as extended", DBCWarning, stacklevel=4)
  if bare_29bit:
    def flag(m: re.Match) -> str:
      frame_id = int(m.group(3))
      return f"{m.group(1)}{m.group(2)}{frame_id | EXTENDED_FLAG if frame_id in bare_29bit else frame_id}"
    text = _ID_REFS.sub(flag, text)
  return text


def _locate_error(text: str, err: Exception) -> tuple[int, str]:
  """Best line number and message for a cantools error."""
  line = getattr(err, "line", None)
  msg = str(err)
  if line:
    return line, msg
  m = re.search(r"line (\d+)", msg)
  if m:
    return int(m.group(1)), msg
  # Semantic errors name a message or signal: point at its definition.
  for name in re.findall(r"\b[A-Z][A-Z0-9_]{2,}\b", msg):
    d = re.search(rf"^\s*(BO_\s+\d+\s+{name}\s*:|SG_\s+{name}\b)", text, re.M)
    if d:
      return _line_of(text, d.start()), msg
  return 1, msg


def load_dbc_text(text: str, path: Path, strict: bool = True) -> Database:
  text = _fix_quirks(text, path)
  try:
    return cantools.database.load_string(text, database_format="dbc", strict=strict)
  except Exception as e:  # cantools wraps parse and layout errors in several types
    inner = e.__cause__ or e
    line, msg = _locate_error(text, inner)
    msg = msg.replace('DBC: "', "").rstrip('"')
    raise DBCError(f"{path}:{line}: {msg}") from None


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
  db = load_dbc_text(text, path)
  try:
    return compile_database(db, path.stem, path)
  except DBCError as e:
    raise DBCError(f"{path}: {e}") from None


def load_dbc(name_or_path: str | Path) -> DBC:
  """A DBC by name (from opendbc/dbc) or by path; compiled once per process."""
  return _load_cached(resolve_dbc_path(name_or_path))
