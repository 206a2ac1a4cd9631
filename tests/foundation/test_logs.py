"""rlog round trip, segments, truncation and garbage."""
import os
import warnings

import pytest

from selfdrive.loggerd.logwriter import RouteWriter
from selfdrive.messaging import new_message
from tools.lib.logreader import LogFormatError, LogReader, LogWarning, segment_files


def _write_route(root, n=250, dt_ns=10_000_000, seg_s=1.0):
  w = RouteWriter(root, "2026-01-01--00-00-00", segment_length_s=seg_s)
  for i in range(n):
    m = new_message("carState")
    m.logMonoTime = i * dt_ns
    m.carState.vEgo = float(i)
    w.write(m.to_bytes(), m.logMonoTime)
  w.close()
  return w


def test_round_trip_over_segments(tmp_path):
  w = _write_route(tmp_path)
  assert [d.name for d in w.segment_dirs] == [f"2026-01-01--00-00-00--{n}" for n in range(3)]
  route = tmp_path / "2026-01-01--00-00-00"
  vs = [e.carState.vEgo for e in LogReader(route)]
  assert vs == [float(i) for i in range(250)]
  # a segment dir, a file, and the directory holding the segments all read
  assert len(list(LogReader(w.segment_dirs[1]))) == 100
  assert len(list(LogReader(w.segment_dirs[2] / "rlog.zst"))) == 50
  assert len(list(LogReader(tmp_path))) == 250


def test_segments_ordered_numerically(tmp_path):
  w = RouteWriter(tmp_path, "r", segment_length_s=0.01)
  for i in range(12):
    m = new_message("carState")
    m.logMonoTime = i * 20_000_000
    m.carState.vEgo = float(i)
    w.write(m.to_bytes(), m.logMonoTime)
  w.close()
  files = segment_files(tmp_path / "r")
  assert [f.parent.name for f in files] == [f"r--{i}" for i in range(12)]
  assert [e.carState.vEgo for e in LogReader(tmp_path / "r")] == [float(i) for i in range(12)]


def test_truncated_segment_returns_prefix_and_warns_with_offset(tmp_path):
  w = RouteWriter(tmp_path, "r", segment_length_s=100, flush_interval_s=0.1)
  for i in range(400):
    m = new_message("carState")
    m.logMonoTime = i * 10_000_000
    m.carState.vEgo = float(i)
    w.write(m.to_bytes(), m.logMonoTime)
  w.flush()  # as a crash would leave it: flushed blocks, no frame end
  f = w.segment_dirs[0] / "rlog.zst"
  data = f.read_bytes()
  f.write_bytes(data[: int(len(data) * 0.7)])
  with pytest.warns(LogWarning, match=r"rlog\.zst: read \d+ events, stopped at decompressed offset \d+"):
    vs = [e.carState.vEgo for e in LogReader(f)]
  assert 100 < len(vs) < 400
  assert vs == [float(i) for i in range(len(vs))]  # a clean prefix, nothing invented


def test_garbage_file_is_a_clear_error(tmp_path):
  f = tmp_path / "rlog.zst"
  f.write_bytes(os.urandom(4096))
  with pytest.raises(LogFormatError, match=r"rlog\.zst: not a zstd file"):
    list(LogReader(f))


def test_corrupt_zstd_payload(tmp_path):
  w = _write_route(tmp_path, n=50, seg_s=100)
  f = w.segment_dirs[0] / "rlog.zst"
  data = bytearray(f.read_bytes())
  for i in range(8, len(data)):
    data[i] ^= 0x5A
  f.write_bytes(bytes(data))
  with pytest.raises(LogFormatError, match="corrupt zstd data"):
    list(LogReader(f))


def test_uncompressed_garbage(tmp_path):
  f = tmp_path / "rlog"
  f.write_bytes(b"\xff" * 64)
  with pytest.raises(LogFormatError, match="not an rlog"):
    list(LogReader(f))


def test_missing_path(tmp_path):
  with pytest.raises(FileNotFoundError, match="no such log file"):
    LogReader(tmp_path / "nope")


def test_finished_file_reads_without_warning(tmp_path):
  _write_route(tmp_path, n=10)
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    assert len(list(LogReader(tmp_path))) == 10
