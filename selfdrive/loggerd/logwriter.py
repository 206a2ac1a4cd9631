"""Crash-safe rlog writing: capnp Events, zstd-compressed, flushed at least every second.

Each Event is written in capnp's standard framing (segment table + segments), so messages are
self-delimiting. The zstd stream is flushed with FLUSH_BLOCK at most `flush_interval_s` apart:
everything before the last flush decompresses even if the process dies mid-write (kill -9).
Segments roll every `segment_length_s` of log time: <root>/<route>--<n>/rlog.zst.
"""
from __future__ import annotations

import time
from pathlib import Path

import zstandard as zstd

SEGMENT_LENGTH_S = 60.0
FLUSH_INTERVAL_S = 0.5
RLOG_NAME = "rlog.zst"


def new_route_name(wall_time: float | None = None) -> str:
  """openpilot-style route name from wall time: 2026-12-14--03-20-00."""
  return time.strftime("%Y-%m-%d--%H-%M-%S", time.localtime(wall_time))


class SegmentWriter:
  """One rlog.zst file; `write` takes serialized Events, `flush` makes them durable."""

  def __init__(self, path: Path, level: int = 3):
    self.path = Path(path)
    self.path.parent.mkdir(parents=True, exist_ok=True)
    self._f = open(self.path, "wb")
    self._z = zstd.ZstdCompressor(level=level).compressobj()
    self.events = 0

  def write(self, data: bytes) -> None:
    chunk = self._z.compress(data)
    if chunk:
      self._f.write(chunk)
    self.events += 1

  def flush(self) -> None:
    self._f.write(self._z.flush(zstd.COMPRESSOBJ_FLUSH_BLOCK))
    self._f.flush()

  def close(self) -> None:
    if self._f.closed:
      return
    self._f.write(self._z.flush(zstd.COMPRESSOBJ_FLUSH_FINISH))
    self._f.close()


class RouteWriter:
  """Writes a route as 60 s segments; the caller gives each event's time (log time, ns)."""

  def __init__(self, root: Path, route: str | None = None, segment_length_s: float = SEGMENT_LENGTH_S,
               flush_interval_s: float = FLUSH_INTERVAL_S, header: list[bytes] | None = None):
    self.root = Path(root)
    self.route = route or new_route_name()
    self.segment_length_ns = int(segment_length_s * 1e9)
    self.flush_interval_ns = int(flush_interval_s * 1e9)
    self.header = list(header or [])   # re-written at the top of every segment (initData, carParams)
    self.segment = -1
    self._writer: SegmentWriter | None = None
    self._segment_start_ns = 0
    self._last_flush_ns = 0

  @property
  def segment_dirs(self) -> list[Path]:
    return [self.root / f"{self.route}--{n}" for n in range(self.segment + 1)]

  def _roll(self, t_ns: int) -> None:
    if self._writer is not None:
      self._writer.close()
    self.segment += 1
    self._writer = SegmentWriter(self.root / f"{self.route}--{self.segment}" / RLOG_NAME)
    self._segment_start_ns = t_ns
    self._last_flush_ns = t_ns
    for data in self.header:
      self._writer.write(data)

  def write(self, data: bytes, t_ns: int) -> None:
    if self._writer is None or t_ns - self._segment_start_ns >= self.segment_length_ns:
      self._roll(t_ns)
    self._writer.write(data)
    if t_ns - self._last_flush_ns >= self.flush_interval_ns:
      self._writer.flush()
      self._last_flush_ns = t_ns

  def flush(self) -> None:
    if self._writer is not None:
      self._writer.flush()

  def close(self) -> None:
    if self._writer is not None:
      self._writer.close()
