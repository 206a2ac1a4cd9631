"""traces.parquet: one row per vehicle and 10 ms step of a platoon run, from either engine.

Columns (units in the names): t_s, vehicle (0 = the scenario lead, i = follower i), x_m (front bumper), v_mps,
a_mps2, gap_m (bumper to bumper to the vehicle ahead), v_target_mps, a_target_mps2 (the latest plan),
v_pid_mps, p_mps2, i_mps2, f_mps2 (the controller's terms), gb, accel_command_mps2 (the ACCEL_COMMAND the car
accepted). The lead's controller columns are NaN.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# column -> the lockstep trace field it comes from
COLUMNS = {"x_m": "x", "v_mps": "v", "a_mps2": "a", "gap_m": "gap", "v_target_mps": "v_target",
           "a_target_mps2": "a_target", "v_pid_mps": "v_pid", "p_mps2": "p", "i_mps2": "i", "f_mps2": "f", "gb": "gb",
           "accel_command_mps2": "accel_command"}


def traces_table(result) -> dict[str, np.ndarray]:
  """The columns of traces.parquet for a PlatoonResult (tools/sim/lockstep.py), vehicle by vehicle."""
  n = len(result.t)
  lead = {"x": result.lead_x, "v": result.lead_v, "a": result.lead_a}
  vehicles = [lead] + list(result.followers)
  cols = {"t_s": np.tile(np.asarray(result.t, float), len(vehicles)),
          "vehicle": np.repeat(np.arange(len(vehicles), dtype=np.int32), n)}
  for col, key in COLUMNS.items():
    cols[col] = np.concatenate([np.asarray(v[key], float) if key in v else np.full(n, np.nan) for v in vehicles])
  return cols


def write_traces(result, path: Path) -> Path:
  import pyarrow as pa
  import pyarrow.parquet as pq
  path = Path(path)
  pq.write_table(pa.table(traces_table(result)), path)
  return path
