"""Vectorized decoding of many frames at once, for log analysis.

    out = decode_frames("toyota_rav4_2017_pt_subset", addresses, datas, ["SPEED.SPEED"])
    frame_idx, values = out["SPEED.SPEED"]

Frames are padded to 8 bytes and read as one 64-bit integer each (big- and little-endian views);
every signal is then a shift and a mask over all frames of its message: NumPy, no loop per frame.
Values equal cantools' per-frame decode (raw * scale + offset). Multiplexed signals are returned
for the frames whose multiplexer selects them. Frames longer than 8 bytes (CAN FD) go through
cantools one by one.
"""
from __future__ import annotations

import difflib
from collections.abc import Sequence

import numpy as np

from opendbc.can.dbc import _signal_spec, load_dbc


def _as_matrix(datas) -> tuple[np.ndarray, np.ndarray | None]:
  """(N, 8) uint8 frames, zero-padded, and their lengths (None when the input cannot tell)."""
  if isinstance(datas, np.ndarray) and datas.dtype.kind == "S":
    fixed = datas.astype("S8")  # S<k> arrays are null-padded: payload length is not recoverable
    return np.frombuffer(fixed.tobytes(), dtype=np.uint8).reshape(-1, 8), None
  lengths = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
  fixed = np.array(datas, dtype="S8") if len(datas) else np.zeros(0, dtype="S8")
  return np.frombuffer(fixed.tobytes(), dtype=np.uint8).reshape(-1, 8), lengths


def _raw(words_be: np.ndarray, words_le: np.ndarray, spec) -> np.ndarray:
  words = words_le if spec.is_little_endian else words_be
  raw = (words >> np.uint64(spec.shift)) & np.uint64(spec.mask)
  if spec.is_signed:
    raw = raw.astype(np.int64)
    raw = np.where(raw >= (1 << (spec.size - 1)), raw - (1 << spec.size), raw)
  return raw


def _scaled(raw: np.ndarray, sig) -> np.ndarray:
  scale, offset = sig.scale, sig.offset
  if isinstance(scale, int) and isinstance(offset, int):
    return raw.astype(np.int64) * scale + offset
  return raw.astype(np.float64) * float(scale) + float(offset)


def _wanted(db, signals: Sequence[str] | None) -> dict:
  """{cantools message: [cantools signal, ...]} for the requested "MESSAGE.SIGNAL" names."""
  if signals is None:
    return {m: list(m.signals) for m in db.messages}
  by_name = {m.name: m for m in db.messages}
  out: dict = {}
  for full in signals:
    msg_name, _, sig_name = full.partition(".")
    m = by_name.get(msg_name)
    if m is None:
      close = difflib.get_close_matches(msg_name, by_name, n=3)
      hint = f"; did you mean {', '.join(close)}?" if close else ""
      raise KeyError(f"unknown message {msg_name!r} in {full!r}{hint}")
    sig = next((s for s in m.signals if s.name == sig_name), None)
    if sig is None:
      close = difflib.get_close_matches(sig_name, [s.name for s in m.signals], n=3)
      raise KeyError(f"unknown signal {sig_name!r} in message {msg_name}"
                     + (f"; did you mean {', '.join(close)}?" if close else ""))
    out.setdefault(m, []).append(sig)
  return out


def decode_frames(dbc, addresses, datas, signals: Sequence[str] | None = None, buses=None,
                  bus: int | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
  """{"MESSAGE.SIGNAL": (frame_indices, values)} for every frame of each message.

  `dbc`: a DBC name or path. `addresses`: int array. `datas`: a sequence of bytes or a NumPy S<k>
  array. `buses` (optional, one per frame) with `bus` selects frames of one bus. Frames whose
  length differs from the DBC's (when lengths are known) are skipped, as cantools would reject them.
  """
  db = load_dbc(dbc).database
  addresses = np.asarray(addresses, dtype=np.int64)
  frames, lengths = _as_matrix(datas)
  if len(frames) != len(addresses):
    raise ValueError(f"{len(addresses)} addresses but {len(frames)} data payloads")
  select = np.ones(len(addresses), dtype=bool)
  if bus is not None:
    if buses is None:
      raise ValueError("bus= needs buses= (one bus number per frame)")
    select &= np.asarray(buses) == bus

  words_be = frames.view(">u8").reshape(-1).astype(np.uint64)
  words_le = frames.view("<u8").reshape(-1).astype(np.uint64)
  order = np.argsort(addresses, kind="stable")
  sorted_addr = addresses[order]

  out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
  for m, sigs in _wanted(db, signals).items():
    lo, hi = np.searchsorted(sorted_addr, [m.frame_id, m.frame_id + 1])
    idx = order[lo:hi]
    idx = idx[select[idx]]
    if lengths is not None:
      idx = idx[lengths[idx] == m.length]
    if m.length > 8:
      out.update(_decode_slow(m, sigs, idx, datas))
      continue
    be, le = words_be[idx], words_le[idx]
    mux_raw = None
    if m.is_multiplexed():
      mux_sig = next(s for s in m.signals if s.is_multiplexer)
      mux_raw = _raw(be, le, _signal_spec(mux_sig, 8))
    for sig in sigs:
      raw = _raw(be, le, _signal_spec(sig, 8))
      keep = slice(None)
      if sig.multiplexer_ids and mux_raw is not None:
        keep = np.isin(mux_raw, sig.multiplexer_ids)
      out[f"{m.name}.{sig.name}"] = (idx[keep], _scaled(raw[keep], sig))
  return out


def _decode_slow(m, sigs, idx, datas):
  values = {s.name: [] for s in sigs}
  kept = []
  for i in idx:
    decoded = m.decode(bytes(datas[i]), decode_choices=False)
    kept.append(i)
    for s in sigs:
      values[s.name].append(decoded.get(s.name, np.nan))
  kept_arr = np.asarray(kept, dtype=np.int64)
  return {f"{m.name}.{n}": (kept_arr, np.asarray(v)) for n, v in values.items()}
