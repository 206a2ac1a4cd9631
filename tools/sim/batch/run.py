"""Run a batch: members checked, split into chunks, chunks run in worker processes, metrics per follower.

    from tools.sim.batch import PlatoonMember, simulate
    res = simulate([PlatoonMember(Oscillation(), [VehicleConfig(), VehicleConfig("mpc")]), ...], duration_s=100)
    res.metrics[b][i]            # member b, follower i: max_abs_dv_mps, amplification, min_spacing_m, ...
    res.collision[b], res.diverged[b]
    simulate(..., traces=True).traces[b]   # PlatoonResult-like per member (lockstep's trace fields, 100 Hz)

Metrics are accumulated tick by tick (no full traces unless traces=True), so memory stays at the states of
the vehicles in flight: a chunk of `chunk_vehicles` vehicles at a time per worker.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from selfdrive.common.numeric import isfinite, logical_not, maximum, minimum, where
from selfdrive.common.realtime import DT_CTRL
from tools.sim.batch.engine import Chunk
from tools.sim.batch.members import Layout, PlatoonMember, check_member
from tools.sim.simulated_civic import RADAR_PERIOD

DEFAULT_CHUNK_VEHICLES = 8192   # per-op overhead (~1-3 us a NumPy call) amortized; measured best of 2k-32k
MIN_SPEED_FOR_TIME_GAP = 1.0
KERNELS = ("auto", "numba", "numpy")
METRIC_FIELDS = ("max_abs_dv_mps", "amplification", "min_spacing_m", "min_time_gap_s", "overshoot_peak_mps",
                 "undershoot_end_mps", "collision", "diverged")


def lead_profile(scenario, n_ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """The lead's (x, v, a) at the start of each tick, exactly as Road.advance moves it."""
  v0 = float(scenario.speed(0.0))
  v_next = np.array([max(scenario.speed(k * DT_CTRL + DT_CTRL), 0.0) for k in range(n_ticks)])
  v = np.concatenate([[v0], v_next[:-1]])
  a = np.concatenate([[0.0], (v_next[:-1] - v[:-1]) / DT_CTRL])
  x = np.cumsum(np.concatenate([[0.0], v_next[:-1] * DT_CTRL]))
  return x, v, a


def disturbance_window(scenario) -> tuple[float, float]:
  """(start, end) s of the lead's disturbance, as the lockstep platoon reports them."""
  phases = getattr(scenario, "phases", None)
  start = phases[0].t_begin_s if phases else getattr(scenario, "t_start", getattr(scenario, "t_step", 0.0))
  return float(start), float(scenario.disturbance_end)


class Accumulator:
  """Per-follower running extremes from which the streaming metrics follow exactly (no traces kept)."""

  def __init__(self, n: int, t0: np.ndarray, t_end: np.ndarray, leader_final_tick: int):
    self.t0, self.t_end = t0, t_end
    self.k0 = np.floor(t0 / DT_CTRL).astype(int)   # the samples around t0 give v(t0) (np.interp)
    self.v_k0 = np.full(n, np.nan)
    self.v_k1 = np.full(n, np.nan)
    self.v_max, self.v_min = np.full(n, -np.inf), np.full(n, np.inf)
    self.v_min_tail = np.full(n, np.inf)
    self.gap_min, self.tg_min = np.full(n, np.inf), np.full(n, np.inf)
    self.diverged = np.zeros(n, bool)
    self.v_last = np.zeros(n)

  def add(self, k: int, v: np.ndarray, gap: np.ndarray) -> None:
    (self.v_k0, self.v_k1, self.v_max, self.v_min, self.v_min_tail, self.gap_min, self.tg_min,
     self.diverged) = metric_step(k, v, gap, self.t0, self.k0, self.t_end, self.v_k0, self.v_k1, self.v_max, self.v_min,
                                  self.v_min_tail, self.gap_min, self.tg_min, self.diverged)
    self.v_last = v

  def arrays(self) -> tuple:
    """The running extremes in metric_step's order, for the compiled kernel to update in place."""
    return (self.v_k0, self.v_k1, self.v_max, self.v_min, self.v_min_tail, self.gap_min, self.tg_min, self.diverged,
            self.v_last)


def metric_step(k, v, gap, t0, k0, t_end, v_k0, v_k1, v_max, v_min, v_min_tail, gap_min, tg_min, diverged):
  """One tick of the running extremes (scalars or arrays; the kernel compiles it): v at the samples around t0,
  v's extremes from t0 on and from t_end on, the smallest gap and time gap, non-finite states."""
  t = k * DT_CTRL
  after = t >= t0
  return (where(k == k0, v, v_k0), where(k == k0 + 1, v, v_k1), maximum(v_max, where(after, v, -math.inf)),
          minimum(v_min, where(after, v, math.inf)), minimum(v_min_tail, where(t >= t_end, v, math.inf)),
          minimum(gap_min, gap), minimum(tg_min, where(v > MIN_SPEED_FOR_TIME_GAP, gap / v, math.inf)),
          diverged | logical_not(isfinite(v)) | logical_not(isfinite(gap)))


@dataclass
class BatchResult:
  members: list[PlatoonMember]
  metrics: list[list[dict]]        # [member][follower]
  collision: list[bool]
  diverged: list[bool]
  traces: list | None              # [member] PlatoonResult when traces=True
  vehicle_steps: int
  kernels: list[str] = field(default_factory=list)   # per chunk: "numba" (compiled) or "numpy" (engine.Chunk)


def _chunks(members: list[PlatoonMember], chunk_vehicles: int) -> list[list[int]]:
  out, cur, size = [], [], 0
  for b, m in enumerate(members):
    if cur and size + len(m.followers) > chunk_vehicles:
      out.append(cur)
      cur, size = [], 0
    cur.append(b)
    size += len(m.followers)
  if cur:
    out.append(cur)
  return out


def chunk_kernel(cps: list[list], traces: bool, kernel: str, members: list[PlatoonMember] | None = None) -> str:
  """Which tick runs a chunk: "numba" (the compiled kernel: linear planners, tables up to kernel.TABLE_WIDTH
  breakpoints, no traces, no sim switches) or "numpy" (engine.Chunk: every planner, traces, sim switches).
  kernel="auto" takes the compiled one where it applies; "numba" insists (ValueError naming what it does not
  cover); "numpy" never compiles."""
  if kernel not in KERNELS:
    raise ValueError(f"kernel: {kernel!r}; expected one of {', '.join(KERNELS)}")
  if kernel == "numpy":
    return "numpy"
  from tools.sim.batch.kernel import uncovered
  reasons: dict[int, str | None] = {}   # a sweep's vehicles share CarParams objects: each read once
  switched = next((f"member {b}, follower {i}: sim switches" for b, m in enumerate(members or [], start=1)
                   for i, cfg in enumerate(m.followers, start=1) if cfg.switches), None)
  why = "traces (traces=True)" if traces else switched or next(
    (f"member {b}, follower {i}: {w}" for b, member in enumerate(cps, start=1) for i, cp in enumerate(member, start=1)
     if (w := reasons[id(cp)] if id(cp) in reasons else reasons.setdefault(id(cp), uncovered(cp)))), None)
  if why is None:
    return "numba"
  if kernel == "numba":
    raise ValueError(f"kernel 'numba' does not cover {why}: use kernel='auto' or 'numpy'")
  return "numpy"


def run_chunk(members: list[PlatoonMember], cps: list[list], n_ticks: int, traces: bool = False,
              mpc_solver: str = "auto", progress=None, kernel: str = "numpy") -> tuple[list[list[dict]], list | None]:
  """Run one chunk in this process: (metrics [member][follower], traces [member] or None). kernel: "numba" or
  "numpy" (as chunk_kernel chose)."""
  layout = Layout(members, cps)
  profiles_by_id: dict[int, tuple] = {}
  profiles = []
  for m in members:
    key = id(m.scenario)
    if key not in profiles_by_id:
      profiles_by_id[key] = lead_profile(m.scenario, n_ticks)
    profiles.append(profiles_by_id[key])
  chunk = Chunk(layout, profiles, n_ticks, mpc_solver, record=traces, noise=_noise(layout, n_ticks))
  windows = [disturbance_window(m.scenario) for m in members]
  t0 = np.array([windows[b][0] for b in layout.platoon])
  t_end = np.array([min(windows[b][1], n_ticks * DT_CTRL) for b in layout.platoon])
  acc = Accumulator(layout.n, t0, t_end, n_ticks - 1)
  lead_acc = Accumulator(len(members), np.array([w[0] for w in windows]),
                         np.array([min(w[1], n_ticks * DT_CTRL) for w in windows]), n_ticks - 1)
  if kernel == "numba":
    from tools.sim.batch.kernel import run_chunk_compiled
    run_chunk_compiled(chunk, acc, lead_acc)
  else:
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
      for k in range(n_ticks):
        lead_acc.add(k, chunk.lead_state(k)[1], np.full(len(members), np.inf))
        acc.add(k, chunk.V, chunk.gap())
        chunk.step()
        if progress is not None and k % 100 == 0:
          progress((k + 1) / n_ticks)
  if progress is not None:
    progress(1.0)
  with np.errstate(invalid="ignore", over="ignore"):
    metrics = _metrics(layout, acc, lead_acc, chunk)
  return metrics, (_platoon_results(layout, chunk, windows, n_ticks) if traces else None)


def _max_abs_dv(acc: Accumulator, i) -> float:
  t0 = acc.t0[i]
  k0 = int(acc.k0[i])
  tk0, tk1 = k0 * DT_CTRL, (k0 + 1) * DT_CTRL
  ref = float(np.interp(t0, [tk0, tk1], [acc.v_k0[i], acc.v_k1[i]])) if math.isfinite(acc.v_k1[i]) else acc.v_k0[i]
  return float(max(acc.v_max[i] - ref, ref - acc.v_min[i]))


def _metrics(layout: Layout, acc: Accumulator, lead_acc: Accumulator, chunk: Chunk) -> list[list[dict]]:
  out: list[list[dict]] = [[] for _ in layout.members]
  for n in range(layout.n):
    b, pos = int(layout.platoon[n]), int(layout.position[n])
    if pos == 1:
      prev_dv, prev_vmax, prev_final = _max_abs_dv(lead_acc, b), lead_acc.v_max[b], lead_acc.v_last[b]
    dv = _max_abs_dv(acc, n)
    diverged = bool(acc.diverged[n])
    gap_min = float(acc.gap_min[n])
    out[b].append({
      "index": pos, "planner": layout.members[b].followers[pos - 1].planner,
      "max_abs_dv_mps": dv, "amplification": dv / prev_dv if prev_dv > 1e-9 else math.nan,
      "min_spacing_m": gap_min, "min_time_gap_s": float(acc.tg_min[n]),
      "overshoot_peak_mps": float(max(acc.v_max[n] - prev_vmax, 0.0)),
      "undershoot_end_mps": float(max(prev_final - acc.v_min_tail[n], 0.0))
      if math.isfinite(acc.v_min_tail[n]) else 0.0,
      "collision": bool(gap_min <= 0.0), "diverged": diverged})
    prev_dv, prev_vmax, prev_final = dv, acc.v_max[n], acc.v_last[n]
  return out


def _noise(layout: Layout, n_ticks: int) -> tuple | None:
  """Radar noise per member from its own generator (seed): the same draws however the batch is chunked.
  (drop, distance m, speed m/s), each (scans, vehicles); None when no member has any."""
  cfgs = layout.configs
  sd = np.array([c.radar.noise_dist_m for c in cfgs])
  sv = np.array([c.radar.noise_speed_mps for c in cfgs])
  p = np.array([c.radar.dropout for c in cfgs])
  if not (sd.any() or sv.any() or p.any()):
    return None
  n_scans = n_ticks // RADAR_PERIOD + 1
  drops, dn, vn = np.zeros((n_scans, layout.n), bool), np.zeros((n_scans, layout.n)), np.zeros((n_scans, layout.n))
  for b, m in enumerate(layout.members):
    cols = np.flatnonzero(layout.platoon == b)
    rng = np.random.default_rng(m.seed)
    u = rng.random((n_scans, len(cols)))
    g = rng.standard_normal((n_scans, len(cols), 2))
    drops[:, cols] = u < p[cols]
    dn[:, cols] = g[:, :, 0] * sd[cols]
    vn[:, cols] = g[:, :, 1] * sv[cols]
  return drops, dn, vn


def _platoon_results(layout: Layout, chunk: Chunk, windows, n_ticks: int) -> list:
  from tools.sim.lockstep import TRACE_FIELDS, PlatoonResult
  t = np.arange(n_ticks) * DT_CTRL
  out = []
  for b, m in enumerate(layout.members):
    cols = np.flatnonzero(layout.platoon == b)
    followers = [{k: chunk.trace[k][:, c].copy() for k in chunk.trace if k in TRACE_FIELDS} for c in cols]
    u = chunk.lead_of[b]
    out.append(PlatoonResult(t, chunk.lead_x[:, u].copy(), chunk.lead_v[:, u].copy(), chunk.lead_a[:, u].copy(),
                             followers, list(m.followers), [], windows[b][0],
                             float(min(windows[b][1], n_ticks * DT_CTRL))))
  return out


def _worker(args):
  return run_chunk(*args)


def simulate(members: list[PlatoonMember], duration_s: float, traces: bool = False, workers: int | None = None,
             chunk_vehicles: int = DEFAULT_CHUNK_VEHICLES, mpc_solver: str = "auto", progress=None,
             kernel: str = "auto") -> BatchResult:
  """Every member for duration_s. Checks every member first (ValueError naming member, follower and field).
  workers: processes (default: every core; 1 = this process). kernel: "auto", "numba" or "numpy" (chunk_kernel);
  BatchResult.kernels says which ran each chunk."""
  if not members:
    raise ValueError("no members: give at least one PlatoonMember")
  if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
    raise ValueError(f"duration_s: {duration_s!r}; expected a finite number of seconds > 0")
  cache: dict = {}
  cps = [check_member(b, m, cache) for b, m in enumerate(members, start=1)]
  n_ticks = int(round(duration_s / DT_CTRL))
  chunks = _chunks(members, chunk_vehicles)
  workers = min(workers or os.cpu_count() or 1, len(chunks))
  kinds = [chunk_kernel([cps[b] for b in c], traces, kernel, [members[b] for b in c]) for c in chunks]
  jobs = [([members[b] for b in c], [cps[b] for b in c], n_ticks, traces, mpc_solver, None, kind)
          for c, kind in zip(chunks, kinds)]
  # compiled chunks run here, one after the other, each over every core (prange); NumPy chunks in processes
  pooled = [c for c, kind in enumerate(kinds) if kind == "numpy"]
  results: list = [None] * len(jobs)
  if workers > 1 and len(pooled) > 1:
    with ProcessPoolExecutor(min(workers, len(pooled))) as pool:
      for c, r in zip(pooled, pool.map(_worker, [jobs[c] for c in pooled])):
        results[c] = r
  for c, job in enumerate(jobs):
    if results[c] is None:
      results[c] = run_chunk(*job[:5], progress if len(jobs) == 1 else None, job[6])
  metrics = [mb for r in results for mb in r[0]]
  trace_list = [tb for r in results for tb in r[1]] if traces else None
  return BatchResult(members, metrics, [any(f["collision"] for f in mb) for mb in metrics],
                     [any(f["diverged"] for f in mb) for mb in metrics], trace_list,
                     n_ticks * sum(len(m.followers) for m in members), kinds)
