"""Read recorded CAN: our rlogs (`can` events) and any capture python-can reads.

python-can's LogReader reads candump (.log), Vector ASC (.asc) and BLF (.blf), PCAN (.trc),
python-can CSV (.csv), SQLite (.db) and ASAM MDF4 (.mf4, needs asammdf). Channels map to panda
bus numbers: by default an integer channel is the bus, `canN`/`vcanN` is N, none is 0; a channel
map ({"can0": 1, ...}) overrides. A capture that breaks mid-file gives every frame before the break
and a CaptureWarning naming the file and the frame index.
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CAPTURE_FORMATS = {".log": "candump -L", ".asc": "Vector ASC", ".blf": "Vector BLF", ".trc": "PCAN TRC",
                   ".csv": "python-can CSV", ".db": "python-can SQLite", ".mf4": "ASAM MDF4 (needs asammdf)"}
TX_ECHO_OFFSET = 128
_CHANNEL_RE = re.compile(r"^v?can(\d+)$")


class CaptureWarning(UserWarning):
  pass


@dataclass
class CanFrames:
  """Frames in time order: t (s), address, data (bytes), bus (panda numbering)."""
  t: np.ndarray
  address: np.ndarray
  data: list[bytes]
  bus: np.ndarray
  source: str

  def __len__(self) -> int:
    return len(self.data)

  def batches(self, period_s: float = 0.01):
    """(t_start, frames) per `period_s` window, the way pandad hands frames to the host."""
    if not len(self):
      return
    # 1 us of slack: timestamps on the 10 ms grid (our own logs) must not fall into the slot before
    k = np.floor((self.t - self.t[0]) / period_s + 1e-4).astype(np.int64)
    bounds = np.flatnonzero(np.diff(k)) + 1
    starts = np.concatenate(([0], bounds))
    ends = np.concatenate((bounds, [len(k)]))
    for s, e in zip(starts, ends):
      yield float(self.t[0] + k[s] * period_s), [(int(self.address[i]), self.data[i], int(self.bus[i]))
                                                 for i in range(s, e)]


def parse_channel_map(text: str | None) -> dict | None:
  """'can0=0,can1=1' -> {'can0': 0, 'can1': 1}."""
  if not text:
    return None
  out = {}
  for item in text.split(","):
    key, sep, bus = item.partition("=")
    if not sep or not bus.strip().isdigit():
      raise ValueError(f"channel map {text!r}: expected CHANNEL=BUS[,CHANNEL=BUS...], e.g. can0=0,can1=1")
    out[key.strip()] = int(bus)
  return out


def _bus_of(channel, channel_map: dict | None) -> int:
  if channel_map is not None:
    for key in (channel, str(channel)):
      if key in channel_map:
        return channel_map[key]
    raise ValueError(f"channel {channel!r} is not in the channel map {channel_map}")
  if channel is None:
    return 0
  if isinstance(channel, int):
    return channel
  m = _CHANNEL_RE.match(str(channel))
  if m:
    return int(m.group(1))
  if str(channel).isdigit():
    return int(channel)
  raise ValueError(f"cannot map CAN channel {channel!r} to a panda bus: give a channel map, e.g. {channel}=1")


def read_capture(path: str | Path, channel_map: dict | None = None) -> CanFrames:
  import can
  path = Path(path)
  if path.suffix.lower() not in CAPTURE_FORMATS:
    accepted = ", ".join(f"{s} ({n})" for s, n in CAPTURE_FORMATS.items())
    raise ValueError(f"{path}: unknown capture format {path.suffix or '(no suffix)'!r}; accepted: {accepted}, "
                     "or a longpilot rlog (rlog.zst, segment or route)")
  if not path.exists():
    raise FileNotFoundError(f"{path}: no such capture")
  t, addr, data, bus = [], [], [], []
  n = 0
  reader = can.LogReader(str(path))
  try:
    for msg in reader:
      n += 1
      if msg.is_error_frame or msg.is_remote_frame:
        continue
      t.append(msg.timestamp)
      addr.append(msg.arbitration_id)
      data.append(bytes(msg.data))
      bus.append(_bus_of(msg.channel, channel_map))
  except ValueError as e:
    if "channel" in str(e):
      raise
    warnings.warn(f"{path}: stopped after frame {n} of a damaged capture: {e}", CaptureWarning, stacklevel=2)
  except Exception as e:  # python-can readers raise many types on damaged files
    warnings.warn(f"{path}: stopped after frame {n} of a damaged capture: {type(e).__name__}: {e}",
                  CaptureWarning, stacklevel=2)
  else:
    problem = _incomplete(path, reader, n)
    if problem:
      warnings.warn(f"{path}: read {n} frames, then the file ends early: {problem}", CaptureWarning, stacklevel=2)
  finally:
    stop = getattr(reader, "stop", None)
    if stop is not None:
      stop()
  order = np.argsort(np.asarray(t, dtype=float), kind="stable")
  return CanFrames(np.asarray(t, dtype=float)[order], np.asarray(addr, dtype=np.int64)[order],
                   [data[i] for i in order], np.asarray(bus, dtype=np.int64)[order], str(path))


def _incomplete(path: Path, reader, n: int) -> str:
  """Formats whose readers stop silently on a cut file: check what the file says it holds."""
  suffix = path.suffix.lower()
  if suffix == ".blf":
    expected = getattr(reader, "object_count", 0)
    if expected and n < expected:
      return f"its header promises {expected} objects (cut short?)"
  if suffix == ".asc":
    with open(path, "rb") as f:
      f.seek(max(0, path.stat().st_size - 200))
      tail = f.read().decode(errors="replace").strip().splitlines()
    if not tail or not tail[-1].strip().lower().startswith("end triggerblock"):
      return "no closing 'End TriggerBlock' line (cut short?)"
  return ""


def frames_from_events(events, source: str = "rlog") -> CanFrames:
  """The car-side frames of our `can` events (panda TX echoes, bus >= 128, left out)."""
  t, addr, data, bus = [], [], [], []
  for e in events:
    if e.which() != "can":
      continue
    ts = e.logMonoTime / 1e9
    for c in e.can:
      if c.src >= TX_ECHO_OFFSET:
        continue
      t.append(ts)
      addr.append(c.address)
      data.append(bytes(c.dat))
      bus.append(c.src)
  return CanFrames(np.asarray(t, dtype=float), np.asarray(addr, dtype=np.int64), data,
                   np.asarray(bus, dtype=np.int64), source)


def is_rlog(path: str | Path) -> bool:
  p = Path(path)
  return p.is_dir() or p.name.startswith("rlog") or not p.exists() and p.parent.is_dir()


def load_frames(path: str | Path, channel_map: dict | None = None) -> CanFrames:
  """Frames from an rlog route/segment/file or from a python-can capture."""
  if is_rlog(path):
    from tools.lib.logreader import LogReader
    return frames_from_events(LogReader(path), str(path))
  return read_capture(path, channel_map)


MATCH_FRACTION = 0.9


def check_dbc_matches(frames: CanFrames, dbc_name: str) -> None:
  """A capture of another car (or the wrong DBC) is an error, not an empty table. A DBC message
  counts as present when >= 90% of the frames with its id have its length and, where the DBC has a
  checksum family, a valid checksum (another car may use the same id for something else)."""
  from opendbc.can.checksums import checksum_for
  from opendbc.can.dbc import load_dbc
  dbc = load_dbc(dbc_name)
  checksum = checksum_for(dbc.name)
  ids = np.unique(frames.address)
  if not len(ids):
    raise ValueError(f"{frames.source}: no CAN frames")
  present, collisions = [], []
  for addr in ids.tolist():
    spec = dbc.by_address.get(addr)
    if spec is None:
      continue
    datas = [frames.data[i] for i in np.flatnonzero(frames.address == addr)[:500]]
    ok = [len(d) == spec.size for d in datas]
    if spec.checksum is not None and checksum is not None:
      ok = [o and spec.checksum.raw(d) == (checksum(addr, d) & spec.checksum.mask) for o, d in zip(ok, datas)]
    (present if np.mean(ok) >= MATCH_FRACTION else collisions).append(spec.name)
  if not present:
    sample = ", ".join(hex(i) for i in ids[:8].tolist())
    why = f" ({', '.join(collisions)} share an id but not its layout or checksum)" if collisions else ""
    raise ValueError(f"{frames.source}: none of its {len(ids)} CAN ids ({sample}...) is a message of DBC "
                     f"{dbc.name}{why}: a capture of another car, or the wrong --dbc")
