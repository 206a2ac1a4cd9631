"""One OpenACC file end to end: read, clean, oscillations, per-follower metrics, calibration, our stack behind
the real leader. Returns the realdata.json content and the arrays the figures need.

realdata.json (the issue's schema, plus what else is useful):
  {"file", "cars", "layout", "meta", "dt_s", "duration_s", "quality": {...},
   "oscillations": [{"index", "kind", "t_start_s", "t_middle_s", "t_end_s", "lead_dv_mps"}],
   "followers": [{"index", "car", "amplification": [per oscillation, null where not observed],
                  "min_time_gap_s", "oscillations": [per-oscillation details],
                  "segments": [[t_start_s, t_end_s], ...],
                  "calibration": {"linear": {"k", "tau_s", "delta_m", "lag_s", "rmse_spacing_m",
                                             "rmse_speed_mps", "std", "ci95", ...},
                                  "idm": {"a_mps2", "b_mps2", "s0_m", "T_s", "v0_mps", ...},
                                  "stack": {planner: {"gb_scale", "gain_scale", ...}} or null},
                  "best_model", "drive": {planner: {"default": {...}, "fitted": {...}}} or null}]}
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tools.analysis.string_stability import min_time_gap
from tools.realdata.calibrate import FitOptions, FitResult, _num, calibrate
from tools.realdata.models import ENGINES, LeaderTrace
from tools.realdata.openacc import OpenAccRecording, read_openacc
from tools.realdata.oscillations import (
  Oscillation,
  OscillationOptions,
  chain,
  follow,
  follower_oscillation,
  lead_oscillations,
  platoon_turning_points,
  turning_points,
)
from tools.realdata.quality import CleanPlatoon, QualityOptions, clean, smooth
from tools.realdata.stack import STACK_ENGINES, STACK_PLANNERS, headway_overrides, window_trace

MODELS = ("linear", "idm")
WINDOW_MARGIN_S = 5.0   # s either side: a stack window always holds the follower's largest oscillation


@dataclass
class AnalysisOptions:
  quality: QualityOptions = field(default_factory=QualityOptions)
  oscillation: OscillationOptions = field(default_factory=OscillationOptions)
  fit: FitOptions = field(default_factory=FitOptions)
  models: tuple[str, ...] = MODELS
  stack: bool = False                  # calibrate our stack (S and gain scale free)
  stack_engine: str = "batch"          # which engine runs our stack (calibration and drive): batch or lockstep
  stack_planners: tuple[str, ...] = ("linear",)
  drive: bool = True                   # drive our stack behind each real leader (default and fitted settings)
  stack_window_s: float = 120.0        # s the stack runs cover, around the largest oscillation (at least it)
  followers: tuple[int, ...] | None = None   # vehicle numbers (2..M) to analyse; None = all
  time_window: tuple[float, float] | None = None   # s, file time range to analyse
  cars: list[str] | None = None

  def validate(self) -> None:
    self.quality.validate()
    self.oscillation.validate()
    self.fit.validate()
    bad = [m for m in self.models if m not in MODELS]
    if bad:
      raise ValueError(f"unknown model {bad[0]!r}; choose from {', '.join(MODELS)}")
    bad = [p for p in self.stack_planners if p not in STACK_PLANNERS]
    if bad:
      raise ValueError(f"unknown stack planner {bad[0]!r}; choose from {', '.join(STACK_PLANNERS)}")
    if self.stack_engine not in STACK_ENGINES:
      raise ValueError(f"unknown stack engine {self.stack_engine!r}; choose from {', '.join(STACK_ENGINES)}")
    if not self.stack_window_s > 0:
      raise ValueError(f"stack window {self.stack_window_s!r} s: expected > 0")


@dataclass
class FollowerResult:
  index: int                                   # vehicle number (2..M)
  traces: list[LeaderTrace]
  fits: dict[str, FitResult]
  stack_fits: dict[str, FitResult]
  window: LeaderTrace | None                   # the stack runs' stretch
  window_sims: dict[str, tuple[np.ndarray, np.ndarray]]   # model/run name -> (spacing, speed) on the window
  json: dict


@dataclass
class Analysis:
  rec: OpenAccRecording
  clean: CleanPlatoon
  oscillations: list[Oscillation]
  matches: list[list]
  followers: list[FollowerResult]
  json: dict


def _slice_recording(rec: OpenAccRecording, window: tuple[float, float]) -> OpenAccRecording:
  t0, t1 = window
  keep = (rec.t >= t0 - 1e-9) & (rec.t <= t1 + 1e-9)
  if keep.sum() < 3:
    raise ValueError(f"{rec.path}: --window {t0:g}:{t1:g} s holds fewer than 3 samples "
                     f"(the file covers {rec.t[0]:g}..{rec.t[-1]:g} s)")
  sl = slice(int(np.flatnonzero(keep)[0]), int(np.flatnonzero(keep)[-1]) + 1)
  pick = lambda a: None if a is None else a[:, sl]  # noqa: E731
  gaps = [g for g in rec.time_gaps if t0 <= g["t_s"] <= t1]
  return OpenAccRecording(rec.path, rec.layout, rec.t[sl], rec.dt, rec.speed[:, sl], rec.spacing[:, sl],
                          pick(rec.east), pick(rec.north), rec.cars, rec.meta, gaps, rec.duplicate_rows,
                          rec.bumper_offset_m, rec.filled_from_gnss, rec.fleet)


def follower_traces(cp: CleanPlatoon, i: int) -> list[LeaderTrace]:
  return [LeaderTrace.from_measured(cp.dt, cp.speed[i - 2, a:b], cp.speed[i - 1, a:b], cp.spacing[i - 2, a:b],
                                    float(cp.t[a])) for a, b in cp.follower_segments(i)]


def _rmse(sim: tuple[np.ndarray, np.ndarray], tr: LeaderTrace) -> dict:
  s, v = sim
  r = lambda x: None if (y := _num(x)) is None else round(y, 3)  # noqa: E731
  return {"rmse_spacing_m": r(np.sqrt(np.mean((s - tr.spacing) ** 2))),
          "rmse_speed_mps": r(np.sqrt(np.mean((v - tr.speed) ** 2)))}


def _embed(cp: CleanPlatoon, tr: LeaderTrace, y: np.ndarray) -> np.ndarray:
  """A trace-length series placed on the recording's time grid (NaN elsewhere)."""
  out = np.full(cp.t.shape, np.nan)
  a = int(round((tr.t0_abs - cp.t[0]) / cp.dt))
  out[a:a + len(y)] = y
  return out


def _largest_oscillation(osc_json: list[dict]) -> tuple[float, float] | None:
  """(centre, span) in s of the follower's largest observed oscillation."""
  seen = [o for o in osc_json if o["dv_mps"] is not None]
  if not seen:
    return None
  o = max(seen, key=lambda o: o["dv_mps"])
  return 0.5 * (o["t_start_s"] + o["t_end_s"]), o["t_end_s"] - o["t_start_s"]


def _sim_amplification(cp: CleanPlatoon, i: int, oscs, matches, v_sim_full: np.ndarray, s_sim_full: np.ndarray,
                       opt: OscillationOptions, k, tau) -> list[float | None]:
  """Amplification per oscillation of a simulated follower behind the REAL leader (vehicle i-1)."""
  vs = smooth(v_sim_full, cp.dt, cp.options.accel_window_s)
  tps = turning_points(vs, opt.min_dv_mps)
  out = []
  for o in oscs:
    lead_m = matches[i - 2][o.index]
    m = follow(lead_m, tps, cp.speed_smooth[i - 2], vs, cp.dt, opt)
    r = follower_oscillation(cp.t, cp.speed[i - 2], v_sim_full, s_sim_full, o, lead_m, m, opt, k, tau,
                             cp.speed_smooth[i - 2], vs)
    out.append(r["amplification"])
  return out


def analyse(path: str, options: AnalysisOptions | None = None,
            progress: Callable[[str], None] | None = None) -> Analysis:
  """The whole analysis of one file (see the module docstring). progress(msg) gets one line per step."""
  opt = options or AnalysisOptions()
  opt.validate()
  say = progress or (lambda _msg: None)
  rec = read_openacc(path, opt.cars)
  if opt.time_window is not None:
    rec = _slice_recording(rec, opt.time_window)
  cp = clean(rec, opt.quality)
  m = rec.n_vehicles
  followers = list(range(2, m + 1)) if opt.followers is None else list(opt.followers)
  bad = [i for i in followers if not 2 <= i <= m]
  if bad:
    raise ValueError(f"{path}: --followers {bad[0]}: the file has vehicles 1..{m} (1 leads; followers are 2..{m})")
  tps = platoon_turning_points(cp.speed_smooth, opt.oscillation)
  oscs = lead_oscillations(tps[0], cp.speed_smooth[0], cp.dt, opt.oscillation)
  matches = chain(oscs, tps, cp.speed_smooth, cp.dt, opt.oscillation)
  say(f"{path}: {m} vehicles, {rec.t[-1] - rec.t[0] + rec.dt:.1f} s at {1 / rec.dt:g} Hz, "
      f"{len(oscs)} lead oscillation(s)")
  for r in cp.reports:
    if not r.clean:
      say("  data: " + r.summary())

  results = []
  for i in followers:
    results.append(_follower(cp, i, oscs, matches, opt, say))

  osc_json = []
  for o in oscs:
    A, B, C = o.lead.a, o.lead.b, o.lead.c
    osc_json.append({"index": o.index, "kind": o.kind, "t_start_s": _num(rec.t[A.i]), "t_middle_s": _num(rec.t[B.i]),
                     "t_end_s": _num(rec.t[C.i]), "lead_dv_mps": _num(abs(cp.speed[0][B.i] - cp.speed[0][A.i]))})
  out = {"file": str(path), "cars": rec.cars, "layout": rec.layout, "meta": rec.meta, "dt_s": rec.dt,
         "t_start_s": float(rec.t[0]), "duration_s": round(float(rec.t[-1] - rec.t[0] + rec.dt), 6),
         "bumper_offset_m": [_num(x) if x is not None else None for x in rec.bumper_offset_m],
         "fleet": rec.fleet, "quality": cp.quality_json(), "oscillations": osc_json,
         "followers": [r.json for r in results]}
  return Analysis(rec, cp, oscs, matches, results, out)


def _follower(cp: CleanPlatoon, i: int, oscs, matches, opt: AnalysisOptions, say) -> FollowerResult:
  rec = cp.rec
  traces = follower_traces(cp, i)
  j: dict = {"index": i, "car": rec.cars[i - 1], "leader": rec.cars[i - 2],
             "segments": [[_num(tr.t0_abs), _num(tr.t0_abs + tr.duration_s)] for tr in traces]}
  valid = cp.follower_valid(i)
  v, s = cp.speed[i - 1], cp.spacing[i - 2]
  j["min_time_gap_s"] = _num(min_time_gap(s[valid], v[valid])) if valid.any() else None
  a = cp.accel[i - 1][valid]
  j["accel_range_mps2"] = [_num(np.nanmin(a)), _num(np.nanmax(a))] if np.isfinite(a).any() else [None, None]
  fits: dict[str, FitResult] = {}
  calib: dict = {"linear": None, "idm": None, "stack": None}
  if not traces:
    say(f"  follower {i} ({rec.cars[i - 1]}): no good stretch of {opt.quality.min_segment_s:g} s; skipped")
    j["note"] = f"no good stretch of at least {opt.quality.min_segment_s:g} s (see quality)"
  for name in opt.models:
    if not traces:
      break
    fit = calibrate(ENGINES[name](), traces, opt.fit)
    fits[name] = fit
    calib[name] = fit.to_json()
    say(f"  follower {i} ({rec.cars[i - 1]}) {name}: " +
        ", ".join(f"{k}={v:.3g}" for k, v in fit.params.items()) +
        f"; RMSE {fit.rmse_spacing_m:.2f} m, {fit.rmse_speed_mps:.2f} m/s ({fit.wall_s:.1f} s)")
  lin = fits.get("linear")
  k_tau = (lin.params["k"], lin.params["tau_s"]) if lin else (None, None)
  per_osc = [follower_oscillation(cp.t, cp.speed[i - 2], v, s, o, matches[i - 2][o.index], matches[i - 1][o.index],
                                  opt.oscillation, *k_tau, cp.speed_smooth[i - 2], cp.speed_smooth[i - 1])
             for o in oscs]
  j["amplification"] = [o["amplification"] for o in per_osc]
  j["oscillations"] = per_osc
  if fits:
    w = opt.fit.speed_weight_s
    score = {n: np.hypot(f.rmse_spacing_m, w * f.rmse_speed_mps) for n, f in fits.items()}
    j["best_model"] = min(score, key=score.get)

  window, window_sims, stack_fits = None, {}, {}
  if traces and (opt.stack or opt.drive):
    longest = max(traces, key=lambda tr: tr.duration_s)
    largest = _largest_oscillation(per_osc)
    center, span = largest if largest is not None else (None, 0.0)
    holder = next((tr for tr in traces if center is not None and tr.t0_abs <= center <= tr.t0_abs + tr.duration_s),
                  longest)
    window = window_trace(holder, center if center is not None else holder.t0_abs + holder.duration_s / 2,
                          max(opt.stack_window_s, span + 2 * WINDOW_MARGIN_S))
    for name, fit in fits.items():
      window_sims[name] = tuple(a[0] for a in ENGINES[name]().simulate(np.array([list(fit.params.values())]), window))
  if opt.stack and window is not None:
    calib["stack"] = {}
    for planner in opt.stack_planners:
      eng = STACK_ENGINES[opt.stack_engine](planner, base_overrides=headway_overrides(planner, calib.get("linear")))
      t0 = time.monotonic()
      fit = calibrate(eng, [window], opt.fit)
      stack_fits[planner] = fit
      calib["stack"][planner] = {**fit.to_json(), "planner": planner,
                                 "gain_scale_per_gb_scale": _num(fit.params["gain_scale"] / fit.params["gb_scale"]),
                                 "headway_from": "linear fit" if lin else "Civic defaults", "engine": opt.stack_engine,
                                 "window_s": [_num(window.t0_abs), _num(window.t0_abs + window.duration_s)]}
      window_sims[f"stack {planner}"] = fit.simulated[0]
      say(f"  follower {i} stack ({planner}): S={fit.params['gb_scale']:.2f}, gain x{fit.params['gain_scale']:.2f}; "
          f"RMSE {fit.rmse_spacing_m:.2f} m, {fit.rmse_speed_mps:.2f} m/s ({fit.evaluations} stacks, {fit.runs} runs, "
          f"{time.monotonic() - t0:.0f} s)")
  j["calibration"] = calib
  if window_sims:
    j["window_s"] = [_num(window.t0_abs), _num(window.t0_abs + window.duration_s)]
    j["rmse_on_window"] = {n: _rmse(sim, window) for n, sim in window_sims.items()}
  j["drive"] = _drive(cp, i, oscs, matches, opt, window, calib, stack_fits, window_sims, k_tau, say) \
      if opt.drive and window is not None else None
  return FollowerResult(i, traces, fits, stack_fits, window, window_sims, j)


def _drive(cp, i, oscs, matches, opt, window, calib, stack_fits, window_sims, k_tau, say) -> dict:
  """Our stack in place of the real follower, behind its real leader: default and fitted settings."""
  out = {"window_s": [_num(window.t0_abs), _num(window.t0_abs + window.duration_s)]}
  real_amp = []
  for o in oscs:
    r = follower_oscillation(cp.t, cp.speed[i - 2], cp.speed[i - 1], cp.spacing[i - 2], o, matches[i - 2][o.index],
                             matches[i - 1][o.index], opt.oscillation, *k_tau, cp.speed_smooth[i - 2],
                             cp.speed_smooth[i - 1])
    inside = r["t_start_s"] is not None and window.t0_abs <= r["t_start_s"] and \
        r["t_end_s"] <= window.t0_abs + window.duration_s
    real_amp.append(r["amplification"] if inside else None)
  out["real"] = {"amplification": real_amp}
  for planner in opt.stack_planners:
    settings = {"default": (STACK_ENGINES[opt.stack_engine](planner), None)}
    fitted_overrides = headway_overrides(planner, calib.get("linear"))
    if fitted_overrides or planner in stack_fits:
      eng = STACK_ENGINES[opt.stack_engine](planner, base_overrides=fitted_overrides)
      theta = np.array(list(stack_fits[planner].params.values())) if planner in stack_fits else None
      settings["fitted"] = (eng, theta)
    res = {}
    for label, (eng, theta) in settings.items():
      th = eng.default_theta if theta is None else theta
      t0 = time.monotonic()
      s_sim, v_sim = (a[0] for a in eng.simulate(th[None, :], window))
      window_sims[f"drive {planner} {label}"] = (s_sim, v_sim)
      amp = _sim_amplification(cp, i, oscs, matches, _embed(cp, window, v_sim), _embed(cp, window, s_sim),
                               opt.oscillation, *k_tau)
      res[label] = {**_rmse((s_sim, v_sim), window), "amplification": [a if r is not None else None
                                                                         for a, r in zip(amp, real_amp)],
                    "min_spacing_m": _num(np.min(s_sim)), "collision": bool(np.min(s_sim) <= 0.0),
                    "gb_scale": _num(th[0]), "gain_scale": _num(th[1]),
                    "overrides": dict(eng.base_overrides), "wall_s": round(time.monotonic() - t0, 2)}
      say(f"  follower {i} drive ({planner}, {label}): RMSE {res[label]['rmse_spacing_m']} m, "
          f"{res[label]['rmse_speed_mps']} m/s; amplification {res[label]['amplification']} "
          f"(real {real_amp}){'; COLLISION' if res[label]['collision'] else ''}")
    out[planner] = res
  return out
