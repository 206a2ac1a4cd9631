"""The lead's oscillations, found automatically, and what each follower makes of them.

Turning points (one vehicle): a zigzag on the Savitzky-Golay smoothed speed over each good stretch.
An extremum is confirmed once the speed has come back from it by at least min_dv_mps; the running
extremum at the end of a stretch closes the last swing (observed only if it lies inside the stretch,
not on its last sample). So every swing between consecutive turning points changes the speed by at
least min_dv_mps, and smaller wiggles (ACC hunting, noise) are not oscillations.

An oscillation = one interior turning point of the lead and its two neighbours: a DIP (max -> min -> max)
at each minimum, a HUMP (min -> max -> min) at each maximum. Its two phases (away, back) are the paper's
deceleration/acceleration phases.

Following the wave: each swing is timed by where it crosses its halfway speed (insensitive to where on a
wavy plateau the extremum sits). Follower i's middle turning point is its first one of the same kind whose
swing crosses halfway within max_lag_s after its leader's (vehicle i-1's) did; its start and end are its
extreme speeds in windows tied to its leader's swing (see follow()). A follower without a match (or
whose match is not observed) has no value for that oscillation, and neither has anyone behind it.

Edges of a swing p -> q (REFERENCE §3's T1 and T1 + dT): T1 = the last sample before the halfway crossing
still within edge_frac of the swing from p's speed (the vehicle starts to react), T1 + dT = the first
local extremum after the crossing within edge_frac of q's speed (its speed change peaks), else q.

Per follower and oscillation:
  amplification    max |v_i(t) - v_i(start extreme)| over its oscillation (T1 of its first phase to
                   T1 + dT of its second) / the same for its leader (REFERENCE §3's plain ratio; > 1
                   amplifies)
  phases           per phase: the speed change of leader and follower, their ratio, and the paper's
                   I_linear with the follower's fitted (k, tau): -k tau + k / |dv_lead| sum |v_rel| dt_hat
                   over the follower's [T1, T1 + dT] on the planner's 0.05 s grid, |dv_lead| = the
                   leader's change over its own phase (ss_index_linear_lagged says why)
  overshoot_mps    how far the follower's maxima of the oscillation pass its leader's (> 0: beyond)
  undershoot_mps   how far its minima go below its leader's
  min_time_gap_s   min spacing / speed (speed > 1 m/s) over its oscillation
  lag_s            delay of its middle turning point behind its leader's
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfdrive.common.realtime import DT_PLAN
from tools.analysis.string_stability import i_linear_closed, min_time_gap
from tools.realdata.openacc import _runs


@dataclass
class OscillationOptions:
  min_dv_mps: float = 1.0    # m/s, smallest swing that counts
  max_lag_s: float = 6.0     # s, a follower's turning point must come within this delay after its leader's
  edge_frac: float = 0.1     # fraction of a swing that marks its start (T1) and its end (T1 + dT)

  def validate(self) -> None:
    if not (self.min_dv_mps > 0 and self.max_lag_s > 0 and 0 < self.edge_frac < 0.5):
      raise ValueError(f"oscillation options: need min_dv_mps > 0, max_lag_s > 0, 0 < edge_frac < 0.5; got {self}")


@dataclass(frozen=True)
class TurningPoint:
  i: int          # sample index of the extremum
  kind: str       # "max" | "min"
  observed: bool  # a real extremum inside a good stretch (not its last sample)
  mid: int        # where the swing INTO this extremum crosses its halfway speed (its own index for a stretch's first)


def _with_mid(v: np.ndarray, tps: list[TurningPoint]) -> list[TurningPoint]:
  out = []
  for j, tp in enumerate(tps):
    mid = tp.i
    if j > 0:
      p = tps[j - 1]
      u = (v[p.i:tp.i + 1] - v[p.i]) / (v[tp.i] - v[p.i])
      mid = p.i + int(np.argmax(u >= 0.5))
    out.append(TurningPoint(tp.i, tp.kind, tp.observed, mid))
  return out


def turning_points(v: np.ndarray, min_dv: float) -> list[TurningPoint]:
  """Zigzag turning points of a speed trace (NaN = not good), per good stretch."""
  out: list[TurningPoint] = []
  for a, n in _runs(np.isfinite(v)):
    stretch: list[TurningPoint] = []
    seg = v[a:a + n]
    i_hi = i_lo = 0
    trend = 0   # +1 rising (tracking a max), -1 falling (tracking a min)
    for j in range(1, n):
      x = seg[j]
      if trend >= 0 and x > seg[i_hi]:
        i_hi = j
      if trend <= 0 and x < seg[i_lo]:
        i_lo = j
      if trend == 0:
        if x - seg[i_lo] >= min_dv:
          stretch.append(TurningPoint(a + i_lo, "min", i_lo > 0, a + i_lo))
          trend, i_hi = 1, j
        elif seg[i_hi] - x >= min_dv:
          stretch.append(TurningPoint(a + i_hi, "max", i_hi > 0, a + i_hi))
          trend, i_lo = -1, j
      elif trend > 0 and seg[i_hi] - x >= min_dv:
        stretch.append(TurningPoint(a + i_hi, "max", True, a + i_hi))
        trend, i_lo = -1, j
      elif trend < 0 and x - seg[i_lo] >= min_dv:
        stretch.append(TurningPoint(a + i_lo, "min", True, a + i_lo))
        trend, i_hi = 1, j
    if trend > 0:
      stretch.append(TurningPoint(a + i_hi, "max", i_hi < n - 1, a + i_hi))
    elif trend < 0:
      stretch.append(TurningPoint(a + i_lo, "min", i_lo < n - 1, a + i_lo))
    out += _with_mid(v, stretch)
  return out


@dataclass(frozen=True)
class Match:
  """One vehicle's turning points in one oscillation, and where the region of its end extremum ends
  (the sample before its next swing, or its good stretch's end): followers look for theirs up to
  max_lag_s later."""
  a: TurningPoint
  b: TurningPoint
  c: TurningPoint
  c_end: int


@dataclass
class Oscillation:
  index: int
  kind: str                  # "dip" | "hump"
  lead: Match


def lead_oscillations(tps: list[TurningPoint], v: np.ndarray, dt: float, opt: OscillationOptions) -> list[Oscillation]:
  """One oscillation per interior turning point of the lead (neighbours in the same good stretch); v is
  its smoothed speed, dt its step (s)."""
  out = []
  for j in range(1, len(tps) - 1):
    a, b, c = tps[j - 1], tps[j], tps[j + 1]
    if a.kind == b.kind or c.kind == b.kind or not b.observed:
      continue   # neighbours from another good stretch (a cut in between)
    nxt = tps[j + 2] if j + 2 < len(tps) and tps[j + 2].kind != c.kind and tps[j + 2].i > c.i else None
    c_end = _edges(v, c, nxt, opt.edge_frac)[0] if nxt is not None else _stretch_end(v, c.i)
    # the start and end extremes nearest the swing (a zigzag extreme may sit anywhere on a long plateau)
    lag_n = int(round(opt.max_lag_s / dt))
    ia = _extreme(v, max(_edges(v, a, b, opt.edge_frac)[0] - lag_n, a.i), b.i, a.kind)
    ic = _extreme(v, b.i, min(_edges(v, b, c, opt.edge_frac)[1] + lag_n, c.i), c.kind)
    a2, b2, c2 = _with_mid(v, [TurningPoint(ia, a.kind, True, ia), b, TurningPoint(ic, c.kind, c.observed, ic)])
    out.append(Oscillation(len(out), "dip" if b.kind == "min" else "hump", Match(a2, b2, c2, c_end)))
  return out


def _stretch_end(v: np.ndarray, i: int) -> int:
  bad = np.flatnonzero(~np.isfinite(v[i:]))
  return i + int(bad[0]) - 1 if bad.size else len(v) - 1


def _extreme(v: np.ndarray, lo: int, hi: int, kind: str) -> int:
  seg = v[lo:hi + 1]
  return lo + int(np.nanargmax(seg) if kind == "max" else np.nanargmin(seg))


def follow(leader: Match | None, tps: list[TurningPoint], v_leader: np.ndarray, v: np.ndarray, dt: float,
           opt: OscillationOptions) -> Match | None:
  """A follower's turning points matching its leader's, or None. v_leader, v: smoothed speeds.

  Start: its extreme speed (of the start's kind) from max_lag_s before its leader's T1 to its middle.
  Middle: its first turning point of the same kind whose swing from that start crosses halfway within
  max_lag_s after its leader's did. End: its extreme from its middle to max_lag_s after the end of its
  leader's end region, observed only if it is not that window's last sample (it has turned). Windows
  tied to the leader keep a long plateau, or the settling at the start of a record, out of the swing;
  the follower's own smaller wiggles (hunting) do not end its swing."""
  if leader is None:
    return None
  A, B, C = leader.a, leader.b, leader.c
  lag_n = int(round(opt.max_lag_s / dt))
  lo0 = max(_edges(v_leader, A, B, opt.edge_frac)[0] - lag_n, 0)
  for b in tps:
    if b.kind != B.kind or b.i <= lo0:
      continue
    if b.i > leader.c_end + lag_n:
      return None
    bad_before = np.flatnonzero(~np.isfinite(v[lo0:b.i + 1]))
    lo = lo0 + int(bad_before[-1]) + 1 if bad_before.size else lo0
    ia = _extreme(v, lo, b.i, A.kind)
    if ia == b.i:
      continue
    a_tp, b_tp = _with_mid(v, [TurningPoint(ia, A.kind, True, ia), TurningPoint(b.i, b.kind, True, b.i)])
    if not B.mid <= b_tp.mid <= B.mid + lag_n:
      continue
    if not b.observed:
      return None
    hi = min(leader.c_end + lag_n, _stretch_end(v, b.i))
    ic = _extreme(v, b.i, hi, C.kind)
    if ic == b.i:
      return None
    c_tp = _with_mid(v, [b_tp, TurningPoint(ic, C.kind, ic < hi and C.observed, ic)])[1]
    return Match(a_tp, b_tp, c_tp, hi)
  return None


def _edges(v: np.ndarray, p: TurningPoint, tp: TurningPoint, frac: float) -> tuple[int, int]:
  """(T1, T1 + dT) of the swing p -> tp: T1 = the last sample before its halfway crossing still within frac
  of the swing from p's speed (the reaction starts); T1 + dT = the first local extremum after the crossing
  within frac of tp's speed (the speed change peaks), else tp itself."""
  u = (v[p.i:tp.i + 1] - v[p.i]) / (v[tp.i] - v[p.i])
  m = tp.mid - p.i
  before = np.flatnonzero(u[:m + 1] <= frac)
  start = p.i + (int(before[-1]) if before.size else 0)
  du = np.diff(u)
  peak = np.flatnonzero((u[m + 1:-1] >= 1 - frac) & (du[m:-1] > 0) & (du[m + 1:] <= 0))
  end = p.i + m + 1 + int(peak[0]) if peak.size else tp.i
  return start, max(end, start + 1)


def ss_index_linear_lagged(t: np.ndarray, v: np.ndarray, v_leader: np.ndarray, k: float, tau: float, i0: int,
                           i1: int, dv_lead: float) -> float:
  """The paper's closed form I_linear = -k tau + k / |dv_lead| sum |v_rel| dt_hat over the follower's
  [T1, T1 + dT] (samples i0..i1, at the planner's step DT_PLAN), with |dv_lead| the LEADER'S change over
  its own phase. (tools/analysis takes dv_lead over the follower's window: right when the follower reacts
  within a fraction of the lead's long ramp, as in the paper's simulation, but real ACC cars lag their
  leader by 1-5 s through dips of a few seconds, and that window then misses most of the leader's change.)"""
  tt = np.arange(t[i0], t[i1] + 1e-9, DT_PLAN)
  if len(tt) < 2:
    return float("nan")
  return i_linear_closed(np.interp(tt, t, v_leader), np.interp(tt, t, v), 0, len(tt), k, tau, DT_PLAN, dv_lead)


def _num(x) -> float | None:
  return round(float(x), 4) if x is not None and np.isfinite(x) else None


def follower_oscillation(t: np.ndarray, v_leader: np.ndarray, v: np.ndarray, spacing: np.ndarray, osc: Oscillation,
                         lead_tps: Match | None, tps: Match | None, opt: OscillationOptions, k: float | None = None,
                         tau: float | None = None, vs_leader: np.ndarray | None = None,
                         vs: np.ndarray | None = None) -> dict:
  """The metrics of one follower in one oscillation (None values where it was not observed). Values come
  from the speeds v_leader, v; timings (T1, peaks) from their smoothed versions vs_leader, vs (default: the same)."""
  vs_leader = v_leader if vs_leader is None else vs_leader
  vs = v if vs is None else vs
  out = {"oscillation": osc.index, "kind": osc.kind, "t_start_s": None, "t_end_s": None, "leader_dv_mps": None,
         "dv_mps": None, "amplification": None, "lag_s": None, "overshoot_mps": None, "undershoot_mps": None,
         "min_time_gap_s": None, "phases": [], "observed": False}
  if lead_tps is None or tps is None:
    return out
  A, B, C = lead_tps.a, lead_tps.b, lead_tps.c
  a, b, c = tps.a, tps.b, tps.c
  lead_w = slice(_edges(vs_leader, A, B, opt.edge_frac)[0], _edges(vs_leader, B, C, opt.edge_frac)[1] + 1)
  w = slice(_edges(vs, a, b, opt.edge_frac)[0], _edges(vs, b, c, opt.edge_frac)[1] + 1)
  lead_dv = float(np.nanmax(np.abs(v_leader[lead_w] - v_leader[A.i])))
  dv = float(np.nanmax(np.abs(v[w] - v[a.i])))
  out.update(t_start_s=_num(t[w.start]), t_end_s=_num(t[w.stop - 1]), leader_dv_mps=_num(lead_dv), dv_mps=_num(dv),
             amplification=_num(dv / lead_dv) if lead_dv > 1e-6 else None, lag_s=_num(t[b.mid] - t[B.mid]),
             observed=True)
  excess = {}
  for lt, ft in ((B, b), (C, c)):
    if not (lt.observed and ft.observed):
      continue
    sign = 1.0 if ft.kind == "max" else -1.0
    key = "overshoot_mps" if ft.kind == "max" else "undershoot_mps"
    excess[key] = max(excess.get(key, -np.inf), sign * (v[ft.i] - v_leader[lt.i]))
  out.update({key: _num(val) for key, val in excess.items()})
  good = np.isfinite(spacing[w]) & np.isfinite(v[w])
  if good.any():
    out["min_time_gap_s"] = _num(min_time_gap(spacing[w][good], v[w][good]))
  for (l0, l1), (f0, f1), name in (((A, B), (a, b), "away"), ((B, C), (b, c), "back")):
    ph = {"phase": name, "kind": "decel" if f1.kind == "min" else "accel", "leader_dv_mps": None, "dv_mps": None,
          "amplification": None, "ss_index_linear": None, "t1_s": None, "dT_s": None}
    if f1.observed and l1.observed:
      ldv, fdv = abs(v_leader[l1.i] - v_leader[l0.i]), abs(v[f1.i] - v[f0.i])
      i0, i1 = _edges(vs, f0, f1, opt.edge_frac)
      ph.update(leader_dv_mps=_num(ldv), dv_mps=_num(fdv), amplification=_num(fdv / ldv) if ldv > 1e-6 else None,
                t1_s=_num(t[i0]), dT_s=_num(t[i1] - t[i0]))
      if k is not None and tau is not None:
        ph["ss_index_linear"] = _num(ss_index_linear_lagged(t, v, v_leader, k, tau, i0, i1, ldv))
    out["phases"].append(ph)
  return out


def platoon_turning_points(speed_smooth: np.ndarray, opt: OscillationOptions) -> list[list[TurningPoint]]:
  return [turning_points(speed_smooth[k], opt.min_dv_mps) for k in range(speed_smooth.shape[0])]


def chain(oscillations: list[Oscillation], tps: list[list[TurningPoint]], speed_smooth: np.ndarray, dt: float,
          opt: OscillationOptions) -> list[list[Match | None]]:
  """matched[k][o]: vehicle k's Match for oscillation o (k = 0 is the lead), None where not followed."""
  matched = [[o.lead for o in oscillations]]
  for k in range(1, len(tps)):
    matched.append([follow(prev, tps[k], speed_smooth[k - 1], speed_smooth[k], dt, opt) for prev in matched[-1]])
  return matched
