"""Run a sweep: configs in fixed chunks on the batch engine, on local processes or a Dask cluster, each chunk's
rows written atomically to OUT/chunks/ as it completes, then OUT/results.parquet and OUT/sweep.json.

The chunks are a function of the definition alone (chunk_configs consecutive config_ids each), and each runs
in one process (tools.sim.batch.simulate, workers=1) with one duration for all configs, so a config's rows are
the same bits whichever executor ran it, in which order, and whether the sweep was resumed.

Metrics: `stream` takes the batch engine's streaming metrics (no traces kept: the cheapest); `full` records
the chunk's traces and computes every per-follower field of metrics.json with
tools.analysis.string_stability.platoon_metrics (the one implementation `longpilot sim` uses), including
settling_time_s, steady_oscillation_mps and the per-phase string-stability indices.
"""
from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from tools.sweep.spec import Sweep, member

CHUNK_DIR = "chunks"
SWEEP_JSON = "sweep.json"
RESULTS = "results.parquet"


def chunk_ids(n_configs: int, chunk_configs: int) -> list[range]:
  return [range(a, min(a + chunk_configs, n_configs)) for a in range(0, n_configs, chunk_configs)]


def _flat_follower(rec: dict, phase_names: list[str]) -> dict:
  """A metrics.json follower record as one flat row: scalars as they are, limited_s.NAME, PHASE.FIELD (the
  phases by name when the scenario's phase names are distinct, e.g. the oscillation's acceleration and
  deceleration; a sine's many half periods are summarized by ss_index alone)."""
  row = {k: v for k, v in rec.items() if not isinstance(v, (dict, list))}
  for k, v in rec.get("limited_s", {}).items():
    row[f"limited_s.{k}"] = v
  if len(set(phase_names)) == len(phase_names):
    for name, ph in zip(phase_names, rec.get("phases", [])):
      for k, v in ph.items():
        if not isinstance(v, (dict, list)) and k != "name":
          row[f"{name}.{k}"] = v
  return row


def run_chunk(definition: dict, ids: list[int], values: list[dict]) -> list[dict]:
  """One chunk in this process: a row per config x follower (config_id, the swept values, the metrics)."""
  from tools.sim.batch import simulate
  s = Sweep(**{k: v for k, v in definition.items()})
  members = [member(s, v) for v in values]
  full = s.metrics == "full"
  res = simulate(members, s.duration(), traces=full, workers=1)
  rows = []
  for b, (cid, v) in enumerate(zip(ids, values)):
    if full:
      from tools.analysis.string_stability import platoon_metrics
      m = platoon_metrics(res.traces[b], members[b].scenario)
      names = [p.name for p in getattr(members[b].scenario, "phases", [])][:len(m["followers"][0]["phases"])]
      followers = [_flat_follower(f, names) for f in m["followers"]]
      for f in followers:   # as the streaming metrics have it (metrics.json: the platoon's collision only)
        f["collision"] = f["min_spacing_m"] is not None and f["min_spacing_m"] <= 0.0
      platoon = {"platoon_string_stable": m["string_stable"], "platoon_collision": m["collision"]}
    else:
      followers = [{k: (None if isinstance(x, float) and math.isnan(x) else x) for k, x in f.items()}
                   for f in res.metrics[b]]
      platoon = {"platoon_collision": res.collision[b]}
    for f in followers:
      rows.append({"config_id": cid, **v, "follower": f.pop("index"), **f, **platoon})
  return rows


def write_rows_atomic(rows: list[dict], path: Path) -> None:
  """The rows as a Parquet file that appears whole or not at all (written aside, renamed)."""
  import pyarrow as pa
  import pyarrow.parquet as pq
  tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
  pq.write_table(pa.Table.from_pylist(rows), tmp)
  os.replace(tmp, path)


def chunk_path(out: Path, n: int) -> Path:
  return out / CHUNK_DIR / f"chunk-{n:06d}.parquet"


def prepare_out(out: Path, s: Sweep, resume: bool) -> set[int]:
  """The chunk numbers already done (with --resume), after checking OUT fits this sweep."""
  out = Path(out)
  if out.exists() and not out.is_dir():
    raise ValueError(f"--out {out}: is a file; expected a directory (created if missing)")
  marker = out / SWEEP_JSON
  if out.exists() and any(out.iterdir()):
    if not marker.exists():
      raise ValueError(f"--out {out}: exists and holds other files (no {SWEEP_JSON}); choose a new or empty directory")
    if not resume:
      raise ValueError(f"--out {out}: holds a sweep already; pass --resume to continue it or choose a new directory")
    try:
      old = json.loads(marker.read_text())
    except (OSError, json.JSONDecodeError) as e:
      raise ValueError(f"--out {out}: {SWEEP_JSON} is unreadable ({e}); choose a new directory") from None
    if old.get("digest") != s.digest():
      raise ValueError(f"--resume: {out} holds another sweep (definition digest {old.get('digest')}, this one "
                       f"{s.digest()}); choose a new directory")
  (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
  done = set()
  for p in (out / CHUNK_DIR).glob("chunk-*.parquet"):
    try:
      done.add(int(p.stem.removeprefix("chunk-")))
    except ValueError:
      continue
  return done


def versions() -> dict:
  from importlib.metadata import PackageNotFoundError, version
  out = {"python": platform.python_version()}
  for pkg in ("longpilot", "numpy", "casadi", "pyarrow", "dask", "distributed"):
    try:
      out[pkg] = version(pkg)
    except PackageNotFoundError:
      out[pkg] = None
  out["git_commit"] = _git_commit()
  return out


def _git_commit() -> str | None:
  """The checkout's commit (with "-dirty" for uncommitted changes), None outside a git checkout."""
  import subprocess
  root = Path(__file__).resolve().parents[2]
  try:
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
    dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, timeout=10)
  except (OSError, subprocess.TimeoutExpired):
    return None
  if head.returncode != 0:
    return None
  return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


class LocalExecutor:
  """Chunks on `workers` local processes (1: this process)."""

  def connect(self) -> None:
    pass

  def close(self) -> None:
    pass

  def __init__(self, workers: int):
    self.workers = workers
    self.name = f"local, {workers} process{'es' if workers > 1 else ''}"

  def run(self, jobs, on_done):
    if self.workers <= 1:
      for n, args in jobs:
        on_done(n, run_chunk(*args))
      return
    with ProcessPoolExecutor(self.workers) as pool:
      pending = {}
      it = iter(jobs)
      for n, args in it:   # at most 2 chunks per worker in flight: memory stays bounded on huge sweeps
        pending[pool.submit(run_chunk, *args)] = n
        if len(pending) >= 2 * self.workers:
          break
      while pending:
        done, _ = wait(pending, return_when=FIRST_COMPLETED)
        for fut in done:
          on_done(pending.pop(fut), fut.result())
          nxt = next(it, None)
          if nxt is not None:
            pending[pool.submit(run_chunk, *nxt[1])] = nxt[0]


class DaskExecutor:
  """Chunks as tasks on a Dask distributed scheduler (tcp://HOST:PORT); its workers need longpilot installed
  (the same version: sweep.json records the client's)."""

  def __init__(self, address: str, timeout_s: float = 30.0):
    self.address, self.timeout_s = address, timeout_s
    self.digest = ""    # set by run_sweep: task keys name the sweep (the same chunk of the same sweep = one task)
    self.name = f"dask {address}"

  def connect(self) -> None:
    """Connect now (before OUT is touched): an unreachable scheduler is a one-line ValueError."""
    from distributed import Client
    try:
      self.client = Client(self.address, timeout=self.timeout_s)
    except (OSError, TimeoutError) as e:
      raise ValueError(f"--scheduler {self.address}: cannot connect within {self.timeout_s:g} s "
                       f"({type(e).__name__}{': ' + str(e).splitlines()[0] if str(e) else ''})") from None

  def run(self, jobs, on_done):
    from distributed import as_completed
    if getattr(self, "client", None) is None:
      self.connect()
    client = self.client
    try:
      futures = {}
      for n, args in jobs:
        futures[client.submit(run_chunk, *args, key=f"longpilot-sweep-{self.digest}-chunk-{n}",
                              pure=False)] = n
      for fut in as_completed(futures):
        on_done(futures[fut], fut.result())
    finally:
      self.close()

  def close(self) -> None:
    if getattr(self, "client", None) is not None:
      self.client.close()
      self.client = None


def run_sweep(s: Sweep, out: Path, executor, resume: bool = False, progress: bool = True) -> dict:
  """Every chunk not yet in OUT, then results.parquet and sweep.json; returns sweep.json's content."""
  import pyarrow as pa
  import pyarrow.parquet as pq
  from tqdm import tqdm
  out = Path(out)
  done = prepare_out(out, s, resume)
  configs = s.configs()
  chunks = chunk_ids(len(configs), s.chunk_size())
  definition = {**s.definition(), "duration_s": s.duration()}
  info = {"digest": s.digest(), "definition": definition, "n_configs": len(configs), "n_chunks": len(chunks),
          "swept": s.swept, "versions": versions(), "executor": executor.name, "complete": False}
  if not (out / SWEEP_JSON).exists():
    _write_json(out / SWEEP_JSON, info)
  executor.digest = s.digest()
  todo = [n for n in range(len(chunks)) if n not in done]
  jobs = ((n, (definition, list(chunks[n]), [configs[i] for i in chunks[n]])) for n in todo)
  bar = tqdm(total=len(configs), initial=len(configs) - sum(len(chunks[n]) for n in todo), unit="config",
             desc="sweep", disable=not progress, file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
  t0 = time.monotonic()

  def on_done(n: int, rows: list[dict]) -> None:
    write_rows_atomic(rows, chunk_path(out, n))
    bar.update(len(chunks[n]))

  try:
    executor.run(jobs, on_done)
  finally:
    bar.close()
  wall = time.monotonic() - t0
  tables = [pq.read_table(chunk_path(out, n)) for n in range(len(chunks))]
  table = pa.concat_tables(tables, promote_options="permissive").sort_by([("config_id", "ascending"),
                                                                         ("follower", "ascending")])
  pq.write_table(table, out / f".{RESULTS}.tmp")
  os.replace(out / f".{RESULTS}.tmp", out / RESULTS)
  ran = sum(len(chunks[n]) for n in todo)
  info.update({"complete": True, "wall_s": round(wall, 3), "configs_run": ran, "chunks_resumed": len(done),
               "configs_per_s": round(ran / wall, 3) if wall > 0 and ran else None,
               "vehicle_seconds_per_s": round(ran * s.followers * s.duration() / wall, 1) if wall > 0 and ran
               else None})
  _write_json(out / SWEEP_JSON, info)
  return info


def _write_json(path: Path, obj) -> None:
  from tools.analysis.outputs import dumps
  tmp = path.with_name(f".{path.name}.tmp")
  tmp.write_text(dumps(obj) + "\n")
  os.replace(tmp, path)
