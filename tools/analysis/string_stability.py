"""String-stability metrics of a platoon run: the paper's time-domain SS indices by their definitions,
per phase, with their closed forms beside them (REFERENCE §3), and the plain measures around them.

Vehicle 0 is the scenario lead, follower j follows vehicle j-1 (its "leader").

Phases. The lead's disturbance is a sequence of phases (the paper's oscillation: an acceleration phase,
then a deceleration phase), each with a direction s (+1 up, -1 down) and the time it begins (the
scenario's `phases`). Each vehicle's speed v has one turning point per phase, found in order:
  * the lead's turning point of phase p is the last sample where s*v_0 is at its maximum between the
    begin of phase p and the begin of phase p+1 (on a plateau: the moment it leaves it);
  * follower j's window of phase p opens at T1 = the disturbance's begin for p = 0 (everyone is in
    steady state before it) and, for p >= 1, at its leader's turning point of phase p-1 (the moment the
    leader's speed starts to move in direction s); it is searched up to the leader's turning point of
    phase p+1 (the end of the run for the last phase): a follower cannot still be heading for its
    phase-p extreme once its leader has completed the next swing;
  * follower j's turning point is the last sample where s*v_j is at its maximum in that window.
T1 is "when the follower starts to react": its radar sees the leader's speed change at once, and the
linear planner's v_target moves in the same planner step. Waiting instead for the follower's own
planned speed to move by a threshold would open the window late and bias the index upward (before
the plan moves visibly the gap grows more slowly than tau * dv_lead); no threshold is used at all.

Per follower j and phase p (x = the planner's own signal: v_target for the linear planner, v_start,
the MPC's surrogate of v_ego, for MPC and IDM, which share that surrogate):
  T1 + dT        the first sample of the window where s*x comes within PEAK_TOLERANCE_MPS of its maximum
                 there: x's change peaks, the plan starts to reduce its overshoot (or undershoot). The
                 tolerance is one quantum of the radar's relative speed on CAN (0.05 m/s): v_target
                 carries that quantization, and a blip at the end of a plateau must not move T1 + dT
                 by seconds.
  dv_x, dv_lead  x_j(T1 + dT) - x_j(T1) and v_(j-1)(T1 + dT) - v_(j-1)(T1): the same window
  I (definition) (|dv_x| - |dv_lead|) / |dv_lead|; > 0: the change grows from leader to follower.
                 Undefined (null) when |dv_lead| < MIN_LEADER_CHANGE_MPS.
  I_closed       linear: -k tau + k / |dv_lead| * sum |v_rel| dt over [T1, T1 + dT), v_rel = v_(j-1) - v_j,
                 k = the planner's slope at the leader's mean speed over the window. It is the
                 definition rewritten with the pure linear law v_target = v_lead + k (gap - delta - tau
                 v_lead) for a constant k, exactly equal to it when v_rel keeps the leader's direction and
                 dv_x has it too (`sign_conditions_hold`). The fork's desired-speed curve (1/3 slope
                 when closer than desired, parabola far away) and a k that changes with speed make it an
                 approximation there.
                 MPC/IDM: the surrogate's update, run every planner step n (dt_hat = 0.05 s, r =
                 dt_hat / dt_p), a_s(n+1) = a_s(n) + r (a_t(n) - a_s(n)) and v_s(n+1) = v_s(n) + dt_hat
                 (a_s(n+1) + a_s(n)) / 2, summed in closed form:
                   dv_start = sum_n dt_hat [(r/2) a_t(n) + (1 - r/2) a_s(n)],
                   a_s(n) = (1-r)^(n-n1) a_s(n1) + sum_{m<n} r (1-r)^(n-1-m) a_t(m),
                 so I_closed = -1 + (sum of the same with |a_t| and s*a_s(n1)) / |dv_lead|: the paper's
                 "-1 + sum |a_target| dt_hat / (2|dv_lead|) + geometric sum of past |a_target|" for the
                 update the planner really runs (REFERENCE writes the geometric term without its outer
                 sum over n, which is not dimensionless). Exact when a_t keeps the leader's direction.
  amplification  the follower's speed swing in the phase (from its previous turning point, or its
                 speed at the disturbance's begin, to this one) over its leader's swing.

Per follower, over the run:
  max_abs_dv_mps        max |v(t) - v(t0)| after the disturbance begins at t0
  amplification         max_abs_dv_mps / the leader's (> 1 amplifies)
  overshoot_mps         max(peak overshoot above the leader's max, end undershoot below the final speed)
  min_spacing_m, min_time_gap_s (the latter over samples with v > 1 m/s)
  p_term_max_mps2, i_term_max_mps2, f_term_max_mps2   the largest |P|, |I|, |F| term after t0
  limited_s             seconds after t0 spent on a limit: plan_accel_max / plan_accel_min (Algorithm 1
                        moved v_pid at the plan's a_max / a_min while v_target asked for more), gas_max /
                        brake_max (the controller's gb at CarParams' gas or brake ceiling); for the linear
                        planner also overshoot_allowance (v_pid at least that far from v_ego: Algorithm 1's
                        clamp), max_runaway and fork_parabola (the planner's desired speed for the recorded
                        gap and leader speed differs from the one without that portion of the curve).
                        Where a follower lags its plan these say which limit held it; `longpilot paper`
                        switches only active elements off in its side runs
  settling_time_s       s after the lead's disturbance ends from which |v - v_final| < SETTLE_BAND_MPS holds
                        to the end of the run, for at least SETTLE_HOLD_S; null (and settled = false) if
                        the run ended before
  steady_oscillation_mps  peak-to-peak speed over the run's last STEADY_WINDOW_S, when the lead is at
                        constant speed over all of that window
  ss_index              the largest per-phase I of the follower
The platoon is string stable when no follower's amplification exceeds 1 and nothing collided; with a
follower that has not settled and no amplification above 1 yet, that is undetermined (null): a
measured maximum of a run still in motion is only a lower bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfdrive.controls.lib.planners.base import PLAN_DT
from tools.analysis.outputs import number

SETTLE_BAND_MPS = 0.1
SETTLE_HOLD_S = 10.0
STEADY_WINDOW_S = 20.0
MIN_LEADER_CHANGE_MPS = 0.1
PEAK_TOLERANCE_MPS = 0.05    # REL_SPEED resolution of the lead-track messages (longpilot_radar.dbc)
MIN_SPEED_FOR_TIME_GAP = 1.0
SIGN_TOLERANCE_MPS = 1e-3    # |v_rel| (m/s), |a_target| (m/s^2) below this keep the closed form's sign conditions
NONFINITE = "not a finite number (the run produced NaN or infinity)"


@dataclass
class Segment:
  """One vehicle's part of one phase (sample indices into the run's time axis)."""
  name: str
  direction: int
  i_t1: int       # window opens (T1)
  i_end: int      # window's search end (exclusive)
  i_turn: int     # the vehicle's speed turning point in this phase


def last_argmax(y: np.ndarray) -> int:
  """Index of the LAST maximum of y (NaN never wins): on a plateau, the moment it is left."""
  y = np.where(np.isnan(y), -np.inf, y)
  return int(np.flatnonzero(y >= np.max(y))[-1])


def peak_time(y: np.ndarray, tolerance: float) -> int:
  """Index of the first sample within `tolerance` of y's maximum (NaN never counts)."""
  y = np.where(np.isnan(y), -np.inf, y)
  return int(np.flatnonzero(y >= np.max(y) - tolerance)[0])


def phase_begins(t: np.ndarray, phases) -> list[int]:
  """Sample index where each phase begins; phases that begin after the run are dropped."""
  return [int(np.searchsorted(t, ph.t_begin_s)) for ph in phases if ph.t_begin_s < t[-1]]


def segment_platoon(t: np.ndarray, speeds: list[np.ndarray], phases) -> list[list[Segment]]:
  """Segments for every vehicle (index 0 = the lead), see the module docstring."""
  n = len(t)
  begins = phase_begins(t, phases)
  phases = list(phases)[:len(begins)]
  lead = []
  for p, (ph, b) in enumerate(zip(phases, begins)):
    end = begins[p + 1] + 1 if p + 1 < len(begins) else n
    lead.append(Segment(ph.name, ph.direction, b, end, b + last_argmax(ph.direction * speeds[0][b:end])))
  out = [lead]
  for v in speeds[1:]:
    leader, mine = out[-1], []
    for p, sg in enumerate(leader):
      t1 = begins[0] if p == 0 else leader[p - 1].i_turn
      end = max(leader[p + 1].i_turn + 1 if p + 1 < len(leader) else n, t1 + 1)
      mine.append(Segment(sg.name, sg.direction, t1, end, t1 + last_argmax(sg.direction * v[t1:end])))
    out.append(mine)
  return out


def swing(v: np.ndarray, segs: list[Segment], p: int) -> float:
  """|speed change| of a vehicle in phase p: from its previous turning point (or T1) to this one."""
  ref = segs[p - 1].i_turn if p > 0 else segs[p].i_t1
  return abs(float(v[segs[p].i_turn] - v[ref]))


def index_definition(x: np.ndarray, v_leader: np.ndarray, i0: int, i1: int) -> tuple[float, float, float]:
  """(I, dv_x, dv_lead) over [i0, i1]; I is NaN when |dv_lead| < MIN_LEADER_CHANGE_MPS."""
  dx, dl = float(x[i1] - x[i0]), float(v_leader[i1] - v_leader[i0])
  if abs(dl) < MIN_LEADER_CHANGE_MPS or not np.isfinite(dx):
    return float("nan"), dx, dl
  return (abs(dx) - abs(dl)) / abs(dl), dx, dl


def i_linear_closed(v_leader: np.ndarray, v: np.ndarray, i0: int, i1: int, k: float, tau: float, dt: float,
                    dv_lead: float) -> float:
  """-k tau + k / |dv_lead| * sum_{i0 <= i < i1} |v_leader - v| dt."""
  if abs(dv_lead) < MIN_LEADER_CHANGE_MPS:
    return float("nan")
  return float(-k * tau + k / abs(dv_lead) * np.sum(np.abs(v_leader[i0:i1] - v[i0:i1])) * dt)


def surrogate_speed_change(a_target: np.ndarray, a_start0: float, dt_hat: float, dt_p: float) -> float:
  """dv_start over len(a_target) planner steps, in closed form (see the module docstring)."""
  r = dt_hat / dt_p
  n = len(a_target)
  decay = (1.0 - r) ** np.arange(n)
  memory = np.concatenate([[0.0], np.convolve(a_target, r * decay)[:n - 1]])   # sum_{m<n} r (1-r)^(n-1-m) a_t(m)
  a_s = decay * a_start0 + memory
  return float(np.sum(dt_hat * (0.5 * r * a_target + (1.0 - 0.5 * r) * a_s)))


def i_mpc_closed(a_target: np.ndarray, a_start0: float, direction: int, dt_hat: float, dt_p: float,
                 dv_lead: float) -> float:
  """-1 + closed-form |dv_start| from |a_target| (and the start's a_start in the phase's direction) / |dv_lead|."""
  if abs(dv_lead) < MIN_LEADER_CHANGE_MPS or len(a_target) == 0:
    return float("nan")
  return -1.0 + surrogate_speed_change(np.abs(a_target), direction * a_start0, dt_hat, dt_p) / abs(dv_lead)


def settling_time(t: np.ndarray, v: np.ndarray, v_final: float, t_from: float) -> float:
  """Seconds after t_from from which |v - v_final| < SETTLE_BAND_MPS holds to the end of the run, for at
  least SETTLE_HOLD_S; NaN if the run ended before. (Not "the first 10 s in the band": a follower deep in a
  slow platoon can sit at its old speed for 10 s before the disturbance reaches it.)"""
  i0 = int(np.searchsorted(t, t_from))
  outside = np.flatnonzero(np.abs(v[i0:] - v_final) >= SETTLE_BAND_MPS)
  start = i0 + (int(outside[-1]) + 1 if len(outside) else 0)
  if start >= len(t) or (len(t) - start) * float(t[1] - t[0]) < SETTLE_HOLD_S - 1e-9:
    return float("nan")
  return float(t[start] - t_from)


COLLISION_GRACE_S = 10.0   # an until-settled run ends this long after a collision (then cars drive through each other)


class UntilSettled:
  """A Platoon.run stop test: True once the lead's disturbance is over and every follower has stayed
  inside the settling band for the last STEADY_WINDOW_S (which covers the SETTLE_HOLD_S of its
  settling time and makes the steady-state window a settled one), or COLLISION_GRACE_S after a collision."""

  def __init__(self, scenario, dt: float):
    self.t_end = float(scenario.disturbance_end)
    self.v_final = float(scenario.speed(self.t_end)) if np.isfinite(self.t_end) else float("nan")
    self.window = int(round(STEADY_WINDOW_S / dt))
    self.dt = dt
    self.collided_at: float | None = None
    self.checked = 0

  def __call__(self, platoon, ticks: int) -> bool:
    t = ticks * self.dt
    if self.collided_at is None and any(min(s.trace["gap"][self.checked:ticks], default=1.0) <= 0.0
                                        for s in platoon.stacks):
      self.collided_at = t
    self.checked = ticks
    if self.collided_at is not None:
      return t >= self.collided_at + COLLISION_GRACE_S
    if not np.isfinite(self.t_end) or t - STEADY_WINDOW_S < self.t_end:
      return False
    return all(bool(np.all(np.abs(np.asarray(s.trace["v"][-self.window:]) - self.v_final) < SETTLE_BAND_MPS))
               for s in platoon.stacks)


def max_abs_dv(t: np.ndarray, v: np.ndarray, t0: float) -> float:
  after = t >= t0
  ref = float(np.interp(t0, t, v))
  return float(np.max(np.abs(v[after] - ref))) if after.any() else 0.0


def min_time_gap(gap: np.ndarray, v: np.ndarray) -> float:
  moving = v > MIN_SPEED_FOR_TIME_GAP
  return float(np.min(gap[moving] / v[moving])) if moving.any() else float("nan")


def overshoot(t: np.ndarray, v: np.ndarray, v_leader: np.ndarray, t0: float, t_end: float) -> tuple[float, float]:
  """(peak overshoot above the leader's max, undershoot below the leader's final speed after t_end)."""
  after = t >= t0
  peak = float(np.max(v[after]) - np.max(v_leader[after])) if after.any() else 0.0
  tail = t >= t_end
  if not tail.any():
    return max(peak, 0.0), 0.0
  under = float(v_leader[-1] - np.min(v[tail]))
  return max(peak, 0.0), max(under, 0.0)


LIMIT_TOLERANCE = 1e-4   # gb, and m/s per 10 ms step: float32 messages round below this


def limit_times(t: np.ndarray, f: dict[str, np.ndarray], CP, t0: float, linear: bool) -> dict:
  """Seconds after t0 on each limit (see the module docstring)."""
  dt = float(t[1] - t[0])
  after = t >= t0
  gb, v = np.nan_to_num(f["gb"]), f["v"]
  gas = np.interp(v, list(CP.gasMaxBP), list(CP.gasMaxV))
  brake = np.interp(v, list(CP.brakeMaxBP), list(CP.brakeMaxV))
  out: dict = {"gas_max": float(np.sum(after & (gb >= gas - LIMIT_TOLERANCE)) * dt),
               "brake_max": float(np.sum(after & (gb <= -brake + LIMIT_TOLERANCE)) * dt)}
  if linear:
    step = np.diff(f["v_pid"], prepend=np.nan)
    prev_pid = np.roll(f["v_pid"], 1)
    want = f["v_target"] - prev_pid
    oa = float(CP.longitudinalTuning.overshootAllowance)
    with np.errstate(invalid="ignore"):
      up = after & (want > LIMIT_TOLERANCE) & (step >= f["a_max"] * dt - LIMIT_TOLERANCE)
      down = after & (want < -LIMIT_TOLERANCE) & (step <= f["a_min"] * dt + LIMIT_TOLERANCE)
      clamp = after & (np.abs(prev_pid - v) >= oa - CURVE_TOLERANCE_MPS)
    out["plan_accel_max"], out["plan_accel_min"] = float(np.sum(up) * dt), float(np.sum(down) * dt)
    out["overshoot_allowance"] = float(np.sum(clamp) * dt)
    out.update({k: float(np.sum(after & changed) * dt) for k, changed in curve_portions(f, CP).items()})
  else:
    for key in ("plan_accel_max", "plan_accel_min"):
      number(out, key, None, "Algorithm 2 (MPC, IDM) does not rate-limit v_pid")
  return out


CURVE_TOLERANCE_MPS = 0.05   # one radar speed quantum: the planner saw the quantized gap and lead speed


def curve_portions(f: dict[str, np.ndarray], CP) -> dict[str, np.ndarray]:
  """Where the linear planner's curve used its runaway floor / the fork's parabola: the planner's own
  desired-speed functions on the recorded gap and leader speed, with and without that portion."""
  from selfdrive.controls.lib.planners.linear_acc import desired_distance, fork_desired_speed, paper_desired_speed
  pp = CP.plannerParams
  gap, v_lead = f["gap"], f["v_lead"]
  s_des = desired_distance(v_lead, float(pp.jamDistance), float(pp.linearTimeHeadway))
  l_slope = np.interp(v_lead, list(pp.linearKBP), list(pp.linearKV))
  runaway, unbounded = float(pp.maxRunawaySpeed), 1e9
  if str(pp.linearVariant) == "fork":
    p_slope = np.interp(v_lead, list(pp.linearPBP), list(pp.linearPV))
    curve = fork_desired_speed(gap, v_lead, s_des, l_slope, p_slope, runaway)
    no_runaway = fork_desired_speed(gap, v_lead, s_des, l_slope, p_slope, unbounded)
    no_parabola = fork_desired_speed(gap, v_lead, s_des, l_slope, unbounded, runaway)
    return {"max_runaway": np.abs(curve - no_runaway) > 1e-6, "fork_parabola": np.abs(curve - no_parabola) > 1e-6}
  curve = paper_desired_speed(gap, v_lead, s_des, l_slope, runaway)
  return {"max_runaway": np.abs(curve - paper_desired_speed(gap, v_lead, s_des, l_slope, unbounded)) > 1e-6}


def plan_steps(f: dict[str, np.ndarray]) -> np.ndarray:
  """Trace samples where a new plan arrived (plan_t changed)."""
  pt = f["plan_t"]
  return np.flatnonzero(np.isfinite(pt) & (np.diff(pt, prepend=np.nan) != 0))


def _phase_record(i: int, p: int, segs, speeds, f, cfg, CP, t, dt) -> dict:
  seg = segs[i][p]
  v, v_leader = speeds[i], speeds[i - 1]
  linear = cfg.planner == "linear"
  x = f["v_target"] if linear else f["v_start"]
  i_x = seg.i_t1 + peak_time(seg.direction * x[seg.i_t1:seg.i_end], PEAK_TOLERANCE_MPS)
  idx, dv_x, dv_lead = index_definition(x, v_leader, seg.i_t1, i_x)
  rec = {"phase": seg.name, "direction": seg.direction, "t1_s": float(t[seg.i_t1]), "t1_plus_dt_s": float(t[i_x]),
         "signal": "v_target" if linear else "v_start", "dv_signal_mps": dv_x, "dv_leader_mps": dv_lead,
         "turning_point_s": float(t[seg.i_turn])}
  too_small = f"the leader's speed change over the window is below {MIN_LEADER_CHANGE_MPS} m/s"
  number(rec, "index", idx, too_small)
  s = seg.direction
  if linear:
    pp = CP.plannerParams
    k = float(np.interp(float(np.mean(v_leader[seg.i_t1:i_x + 1])), list(pp.linearKBP), list(pp.linearKV)))
    closed = i_linear_closed(v_leader, v, seg.i_t1, i_x, k, float(pp.linearTimeHeadway), dt, dv_lead)
    rel = v_leader[seg.i_t1:i_x] - v[seg.i_t1:i_x]
    signs = bool(np.all(s * rel >= -SIGN_TOLERANCE_MPS)) and s * dv_x >= 0
    rec["k_per_s"] = k
  else:
    steps = plan_steps(f)
    steps = steps[(steps >= steps[steps <= seg.i_t1].max(initial=0)) & (steps <= i_x)] if len(steps) else steps
    a_t = f["a_target"][steps[:-1]] if len(steps) > 1 else np.zeros(0)
    a_s0 = float(f["a_start"][steps[0]]) if len(steps) else float("nan")
    closed = i_mpc_closed(a_t, a_s0, s, float(CP.radarTimeStep), PLAN_DT, dv_lead)
    signs = bool(np.all(s * a_t >= -SIGN_TOLERANCE_MPS)) and s * dv_x >= 0
  number(rec, "index_closed_form", closed, too_small)
  rec["sign_conditions_hold"] = bool(signs)
  return rec


def platoon_metrics(result, scenario) -> dict:
  """metrics.json content for a PlatoonResult of `scenario` (phases, disturbance_end, speed(t))."""
  t = result.t
  dt = float(t[1] - t[0])
  t0, t_end = result.disturbance_start, float(scenario.disturbance_end)
  finite_end = np.isfinite(t_end)
  v_final = float(scenario.speed(t_end)) if finite_end else float("nan")
  speeds = [result.lead_v] + [f["v"] for f in result.followers]
  phases = list(getattr(scenario, "phases", []))
  segs = segment_platoon(t, speeds, phases) if phases else []
  steady_from = float(t[-1]) + dt - STEADY_WINDOW_S
  out = []
  prev_dv = max_abs_dv(t, result.lead_v, t0)
  for i, (f, cfg) in enumerate(zip(result.followers, result.configs), start=1):
    v = f["v"]
    CP = cfg.car_params()
    rec: dict = {"index": i, "planner": cfg.planner}
    dv = max_abs_dv(t, v, t0)
    number(rec, "max_abs_dv_mps", dv, NONFINITE)
    number(rec, "amplification", dv / prev_dv if prev_dv > 1e-9 else None, "the leader's speed never changed")
    number(rec, "min_spacing_m", float(np.min(f["gap"])), NONFINITE)
    number(rec, "min_time_gap_s", min_time_gap(f["gap"], v), f"never faster than {MIN_SPEED_FOR_TIME_GAP} m/s")
    peak, under = overshoot(t, v, speeds[i - 1], t0, t_end if finite_end else t[-1])
    number(rec, "overshoot_mps", max(peak, under), NONFINITE)
    number(rec, "overshoot_peak_mps", peak, NONFINITE)
    number(rec, "undershoot_end_mps", under, NONFINITE)
    after = t >= t0
    for key, name in (("p", "p_term_max_mps2"), ("i", "i_term_max_mps2"), ("f", "f_term_max_mps2")):
      number(rec, name, float(np.nanmax(np.abs(f[key][after]), initial=0.0)), NONFINITE)
    if finite_end:
      st = settling_time(t, v, v_final, t_end)
      number(rec, "settling_time_s", st, f"did not settle: |v - {v_final:g}| < {SETTLE_BAND_MPS} m/s did not "
             f"hold for the last {SETTLE_HOLD_S:g} s of the run (it ended at {t[-1] + dt:g} s)")
      rec["settled"] = bool(np.isfinite(st))
    else:
      number(rec, "settling_time_s", None, "the lead never reaches a constant speed in this scenario")
      rec["settled"] = False
    if finite_end and steady_from >= t_end:
      tail = v[t >= steady_from]
      number(rec, "steady_oscillation_mps", float(np.max(tail) - np.min(tail)), NONFINITE)
    else:
      number(rec, "steady_oscillation_mps", None, f"the lead is not at constant speed over the run's last "
             f"{STEADY_WINDOW_S:g} s")
    rec["limited_s"] = limit_times(t, f, CP, t0, cfg.planner == "linear")
    rec["phases"] = []
    for p in range(len(segs[i]) if segs else 0):
      ph = _phase_record(i, p, segs, speeds, f, cfg, CP, t, dt)
      leader_swing = swing(speeds[i - 1], segs[i - 1], p)
      number(ph, "amplification", swing(v, segs[i], p) / leader_swing if leader_swing >= MIN_LEADER_CHANGE_MPS
             else None, f"the leader's swing in this phase is below {MIN_LEADER_CHANGE_MPS} m/s")
      rec["phases"].append(ph)
    idx = [ph["index"] for ph in rec["phases"] if ph["index"] is not None]
    number(rec, "ss_index", max(idx) if idx else None,
           "no phase with a defined index" if phases else "the scenario defines no acceleration/deceleration phases")
    out.append(rec)
    prev_dv = dv
  return {"followers": out, **platoon_verdict(out, bool(result.collision)),
          "lead_max_abs_dv_mps": max_abs_dv(t, result.lead_v, t0), "final_speed_mps": v_final if finite_end else None,
          "disturbance_start_s": t0, "disturbance_end_s": t_end if finite_end else None,
          "duration_s": float(t[-1] + dt)}


def platoon_verdict(followers: list[dict], collision: bool) -> dict:
  """collision, all_settled, string_stable (None = undetermined, with its reason)."""
  amps = [f["amplification"] for f in followers if f["amplification"] is not None]
  unsettled = [f["index"] for f in followers if not f["settled"]]
  out: dict = {"collision": collision, "all_settled": not unsettled}
  if collision:
    out["string_stable"] = False
  elif any(a > 1.0 for a in amps):
    out["string_stable"] = False
  elif unsettled:
    out["string_stable"] = None
    out["null_reasons"] = {"string_stable": f"followers {unsettled} had not settled when the run ended; no "
                                            "amplification above 1 so far, but their maxima may not be final"}
  else:
    out["string_stable"] = bool(amps) and all(a <= 1.0 for a in amps)
  return out
