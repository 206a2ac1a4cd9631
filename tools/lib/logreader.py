"""Read rlogs: a segment file, a segment directory or a whole route, Events in order.

Truncated or partly corrupted files give every complete Event before the damage, then a
LogWarning naming the file and the offset (in the decompressed stream) where reading stopped.
A file that is not an rlog at all raises LogFormatError naming the file.
"""
from __future__ import annotations

import re
import struct
import warnings
from collections.abc import Iterator
from pathlib import Path

import zstandard as zstd

from selfdrive.loggerd.logwriter import RLOG_NAME
from selfdrive.messaging.schema import log_from_bytes

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_SEGMENT_RE = re.compile(r"^(?P<route>.+)--(?P<n>\d+)$")
MAX_SEGMENTS_PER_MESSAGE = 512


class LogFormatError(ValueError):
  """The file is not an rlog (not zstd, or no capnp Event at its start)."""


class LogWarning(UserWarning):
  """Part of a log could not be read; what came before it was returned."""


def _decompress(path: Path, raw: bytes) -> tuple[bytes, str | None]:
  """All data that decompresses, and a reason when the stream stops early."""
  dobj = zstd.ZstdDecompressor().decompressobj()
  out = []
  step = 1 << 16
  try:
    for i in range(0, len(raw), step):
      out.append(dobj.decompress(raw[i:i + step]))
  except zstd.ZstdError as e:
    if not out or not any(out):
      raise LogFormatError(f"{path}: corrupt zstd data ({e})") from None
    return b"".join(out), f"corrupt zstd data after {sum(map(len, out))} bytes ({e})"
  data = b"".join(out)
  if not dobj.eof:
    return data, "file ends mid-frame (truncated: writer killed or copy cut short)"
  return data, None


def _split_messages(data: bytes) -> tuple[list[bytes], int]:
  """Split capnp-framed messages; returns (messages, offset where complete messages end)."""
  msgs, off, n = [], 0, len(data)
  while off + 4 <= n:
    count = struct.unpack_from("<I", data, off)[0] + 1
    if count > MAX_SEGMENTS_PER_MESSAGE:
      break
    header = 4 + 4 * count
    header += header % 8  # pad the segment table to a word boundary
    if off + header > n:
      break
    sizes = struct.unpack_from(f"<{count}I", data, off + 4)
    end = off + header + 8 * sum(sizes)
    if end > n:
      break
    msgs.append(data[off:end])
    off = end
  return msgs, off


def read_segment_bytes(path: Path) -> list[bytes]:
  """Serialized Events of one rlog file (rlog.zst or uncompressed rlog)."""
  path = Path(path)
  raw = path.read_bytes()
  if raw[:4] == ZSTD_MAGIC:
    data, problem = _decompress(path, raw)
  elif path.suffix == ".zst":
    raise LogFormatError(f"{path}: not a zstd file (starts with {raw[:4].hex() or 'nothing'}); "
                         "expected an rlog.zst written by loggerd")
  else:
    data, problem = raw, None
  msgs, end = _split_messages(data)
  if not msgs and data:
    raise LogFormatError(f"{path}: no capnp Event at the start of the data; not an rlog")
  valid = []
  for i, m in enumerate(msgs):
    try:
      log_from_bytes(m).which()
    except Exception as e:  # capnp raises KjException for malformed pointers
      problem = f"malformed Event #{i} ({e})"
      end = sum(map(len, valid))
      break
    valid.append(m)
  if problem is None and end < len(data):
    problem = f"{len(data) - end} trailing bytes are not a complete Event"
  if problem is not None:
    warnings.warn(f"{path}: read {len(valid)} events, stopped at decompressed offset {end}: {problem}",
                  LogWarning, stacklevel=3)
  return valid


def segment_files(path: Path) -> list[Path]:
  """The rlog files behind `path`: a file, a segment dir, a route dir, or a route prefix."""
  path = Path(path)
  if path.is_file():
    return [path]
  if path.is_dir():
    own = [path / RLOG_NAME, path / "rlog"]
    for f in own:
      if f.is_file():
        return [f]
    segs = [d for d in path.iterdir() if d.is_dir() and _SEGMENT_RE.match(d.name)]
    if segs:
      return _ordered(segs)
    raise FileNotFoundError(f"{path}: no {RLOG_NAME} and no <route>--<n> segment directories inside")
  parent, prefix = path.parent, path.name
  segs = [d for d in parent.glob(f"{prefix}--*") if d.is_dir() and _SEGMENT_RE.match(d.name)] \
    if parent.is_dir() else []
  if not segs:
    raise FileNotFoundError(f"{path}: no such log file, segment or route")
  return _ordered(segs)


def _ordered(segment_dirs: list[Path]) -> list[Path]:
  routes = {_SEGMENT_RE.match(d.name)["route"] for d in segment_dirs}
  if len(routes) > 1:
    raise ValueError(f"{segment_dirs[0].parent}: holds several routes ({', '.join(sorted(routes))}); "
                     "pass one route as <dir>/<route>")
  segment_dirs = sorted(segment_dirs, key=lambda d: int(_SEGMENT_RE.match(d.name)["n"]))
  files = []
  for d in segment_dirs:
    f = next((d / n for n in (RLOG_NAME, "rlog") if (d / n).is_file()), None)
    if f is not None:
      files.append(f)
  return files


class LogReader:
  """Iterate Events (capnp readers) of a log file, segment or route, in segment order."""

  def __init__(self, path: str | Path, sort_by_time: bool = False):
    self.files = segment_files(Path(path))
    self.sort_by_time = sort_by_time

  def raw(self) -> Iterator[bytes]:
    for f in self.files:
      yield from read_segment_bytes(f)

  def __iter__(self) -> Iterator:
    events = (log_from_bytes(b) for b in self.raw())
    if self.sort_by_time:
      yield from sorted(events, key=lambda e: e.logMonoTime)
    else:
      yield from events
