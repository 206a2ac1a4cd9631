"""Route -> one table (CSV or Parquet): time, the ACC variables and any decoded CAN signals.

Rows follow controlsState (100 Hz); the latest carState, radarState, longitudinalPlan and
simState values are carried forward onto each row. Units are in the column names. For a
CAN-only capture (no controlsState) rows are a 10 ms grid of the requested signals.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from opendbc.can import decode_frames

# column -> (service, path inside it)
ACC_COLUMNS: dict[str, tuple[str, str]] = {
  "v_ego_mps": ("carState", "vEgo"),
  "a_ego_mps2": ("carState", "aEgo"),
  "v_lead_mps": ("radarState", "leadOne.vLead"),
  "d_rel_m": ("radarState", "leadOne.dRel"),
  "lead_status": ("radarState", "leadOne.status"),
  "v_target_mps": ("longitudinalPlan", "vTarget"),
  "a_target_mps2": ("longitudinalPlan", "aTarget"),
  "v_start_mps": ("longitudinalPlan", "vStart"),
  "a_start_mps2": ("longitudinalPlan", "aStart"),
  "v_pid_mps": ("controlsState", "vPid"),
  "a_pid_mps2": ("controlsState", "aPid"),
  "p_term_mps2": ("controlsState", "upAccelCmd"),
  "i_term_mps2": ("controlsState", "uiAccelCmd"),
  "f_term_mps2": ("controlsState", "ufAccelCmd"),
  "control_mps2": ("controlsState", "control"),
  "gb": ("controlsState", "gb"),
  "long_control_state": ("controlsState", "longControlState"),
  "enabled": ("controlsState", "enabled"),
  "sim_a_true_mps2": ("simState", "a"),
  "sim_v_true_mps": ("simState", "v"),
}
GRID_S = 0.01


def _get(obj, path: str):
  for part in path.split("."):
    obj = getattr(obj, part)
  if hasattr(obj, "raw"):   # capnp enum
    return int(obj.raw)
  return float(obj) if not isinstance(obj, bool) else int(obj)


def acc_table(events) -> dict[str, np.ndarray]:
  latest: dict[str, object] = {}
  rows: dict[str, list] = {"t_s": [], **{c: [] for c in ACC_COLUMNS}}
  services = {svc for svc, _ in ACC_COLUMNS.values()}
  for e in events:
    which = e.which()
    if which not in services:
      continue
    latest[which] = getattr(e, which)
    if which != "controlsState":
      continue
    rows["t_s"].append(e.logMonoTime / 1e9)
    for col, (svc, path) in ACC_COLUMNS.items():
      rows[col].append(_get(latest[svc], path) if svc in latest else np.nan)
  table = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
  if not all(np.isfinite(table["sim_v_true_mps"])) or not len(table["t_s"]):
    table.pop("sim_a_true_mps2")
    table.pop("sim_v_true_mps")
  return table


def add_signals(table: dict, frames, dbc: str, signals: list[str], bus: int | None = None) -> dict:
  """Decoded CAN signals carried forward onto the table's times (NaN before their first frame)."""
  decoded = decode_frames(dbc, frames.address, frames.data, signals, buses=frames.bus, bus=bus)
  t_rows = table["t_s"]
  for name in signals:
    idx, values = decoded[name]
    ts = frames.t[idx]
    col = np.full(len(t_rows), np.nan)
    if len(ts):
      j = np.searchsorted(ts, t_rows, side="right") - 1
      ok = j >= 0
      col[ok] = values[j[ok]]
    table[name] = col
  return table


def grid_table(frames) -> dict:
  t = np.arange(frames.t[0], frames.t[-1] + GRID_S / 2, GRID_S)
  return {"t_s": t}


def write_table(table: dict, out: Path) -> Path:
  out = Path(out)
  out.parent.mkdir(parents=True, exist_ok=True)
  if out.suffix == ".parquet":
    import pyarrow as pa
    import pyarrow.parquet as pq
    pq.write_table(pa.table({k: np.asarray(v) for k, v in table.items()}), out)
  elif out.suffix == ".csv":
    cols = list(table)
    with open(out, "w", newline="") as f:
      w = csv.writer(f)
      w.writerow(cols)
      for row in zip(*(table[c] for c in cols)):
        w.writerow([f"{x:.9g}" for x in row])
  else:
    raise ValueError(f"{out}: choose a .csv or .parquet output")
  return out
