"""String-stability metrics of a platoon (REFERENCE §3), from trajectories.

Per follower i (vehicle i-1 is its leader; vehicle 0 is the scenario lead):
  max_abs_dv       max |v_i(t) - v_i(t0)| over the run after t0 (the disturbance start), m/s
  amplification    max_abs_dv_i / max_abs_dv_(i-1): > 1 amplifies, < 1 dampens
  min_spacing_m    min gap to the leader (bumper to bumper)
  min_time_gap_s   min gap / v over samples with v > 1 m/s
  overshoot_mps    max(peak overshoot, end undershoot): how far v_i goes past its leader's extremes
                   (above the leader's peak speed, or below the leader's final speed after it)
  ss_index         the paper's time-domain index, > 0 = amplification:
                   linear:  I = -k tau + k / |dv_lead| * sum |v_rel| dt_hat over the reaction window
                   mpc/idm: I = sum |a_target_i| dt / sum |a_(i-1)| dt - 1 over the same window
                   (the planner-level counterpart from a_target; our reading of the paper's I_mpc)
The reaction window runs from the disturbance start to its end plus a settling margin.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

DT_HAT = 0.05        # s, planner step
SETTLE_MARGIN_S = 20.0
MIN_SPEED_FOR_TIME_GAP = 1.0


@dataclass
class FollowerMetrics:
  index: int
  max_abs_dv: float
  amplification: float
  min_spacing_m: float
  min_time_gap_s: float
  overshoot_mps: float
  overshoot_peak_mps: float
  undershoot_end_mps: float
  ss_index: float
  planner: str


def _window(t: np.ndarray, start: float, end: float) -> np.ndarray:
  return (t >= start) & (t <= end)


def max_abs_dv(t: np.ndarray, v: np.ndarray, t0: float) -> float:
  after = t >= t0
  ref = float(np.interp(t0, t, v))
  return float(np.max(np.abs(v[after] - ref))) if after.any() else 0.0


def min_time_gap(gap: np.ndarray, v: np.ndarray) -> float:
  moving = v > MIN_SPEED_FOR_TIME_GAP
  return float(np.min(gap[moving] / v[moving])) if moving.any() else float("inf")


def overshoot(t: np.ndarray, v: np.ndarray, v_leader: np.ndarray, t0: float, t_end: float) -> tuple[float, float]:
  """(peak overshoot above the leader's max, undershoot below the leader's final speed after t_end)."""
  after = t >= t0
  peak = float(np.max(v[after]) - np.max(v_leader[after])) if after.any() else 0.0
  tail = t >= t_end
  if not tail.any():
    return max(peak, 0.0), 0.0
  final = float(v_leader[-1])
  under = float(final - np.min(v[tail]))
  return max(peak, 0.0), max(under, 0.0)


def ss_index_linear(t, v, v_leader, k: float, tau: float, t0: float, t1: float) -> float:
  w = _window(t, t0, t1)
  dv_lead = float(np.max(v_leader[w]) - np.min(v_leader[w])) if w.any() else 0.0
  if dv_lead <= 1e-6:
    return float("nan")
  step = max(int(round(DT_HAT / float(np.median(np.diff(t))))), 1)
  v_rel = np.abs(v_leader[w] - v[w])[::step]
  return float(-k * tau + k / dv_lead * np.sum(v_rel) * DT_HAT)


def ss_index_accel(t, a_target, a_leader, t0: float, t1: float) -> float:
  w = _window(t, t0, t1)
  denom = float(np.sum(np.abs(a_leader[w])))
  if denom <= 1e-9:
    return float("nan")
  return float(np.sum(np.abs(np.nan_to_num(a_target[w]))) / denom - 1.0)


def platoon_metrics(result) -> dict:
  """metrics.json content for a PlatoonResult."""
  t = result.t
  t0, t_end = result.disturbance_start, result.disturbance_end
  t1 = min(t_end + SETTLE_MARGIN_S, float(t[-1]))
  out = []
  prev_v, prev_a = result.lead_v, result.lead_a
  prev_dv = max_abs_dv(t, prev_v, t0)
  for i, (f, cfg) in enumerate(zip(result.followers, result.configs), start=1):
    dv = max_abs_dv(t, f["v"], t0)
    peak, under = overshoot(t, f["v"], prev_v, t0, t_end)
    CP = cfg.car_params()
    if cfg.planner == "linear":
      pp = CP.plannerParams
      k = float(np.interp(float(np.median(prev_v)), list(pp.linearKBP), list(pp.linearKV)))
      ss = ss_index_linear(t, f["v"], prev_v, k, pp.linearTimeHeadway, t0, t1)
    else:
      ss = ss_index_accel(t, f["a_target"], prev_a, t0, t1)
    out.append(FollowerMetrics(i, dv, dv / prev_dv if prev_dv > 1e-9 else float("nan"), float(np.min(f["gap"])),
                               min_time_gap(f["gap"], f["v"]), max(peak, under), peak, under, ss, cfg.planner))
    prev_v, prev_a, prev_dv = f["v"], f["a"], dv
  amps = [m.amplification for m in out if np.isfinite(m.amplification)]
  return {
    "followers": [asdict(m) for m in out],
    "collision": bool(result.collision),
    "string_stable": bool(all(a <= 1.0 for a in amps)) if amps else None,
    "lead_max_abs_dv": max_abs_dv(t, result.lead_v, t0),
    "disturbance_start_s": t0,
    "disturbance_end_s": t_end,
    "duration_s": float(t[-1] + (t[1] - t[0])),
  }
