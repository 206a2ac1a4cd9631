"""Calibrate a follower engine to a real follower: bounded least squares on spacing (and speed), multi-start.

Residuals, over every good stretch (trace) of the follower, one per sample and channel:
    spacing_sim - spacing_meas (m)   and   speed_weight_s * (speed_sim - speed_meas) (m/s x s = m)
minimised by scipy.optimize.least_squares (trust-region reflective, the parameter bounds of the engine).

Starts: for a batched engine (one run simulates many parameter sets), `screen` candidates (a Latin
hypercube over the bounds, log-uniform for scale parameters, plus the engine's typical values) are
simulated in one run and the best `starts` of them are refined side by side; the Jacobian is a forward
difference whose P columns are simulated in the same run as the point itself, and the starts' trial points
go to the engine together (_Batcher): one run per round of trial points gives every start its residuals and,
if its step is taken, its Jacobian. A run of the stack on the batch engine costs seconds, about the same for
1 or 20 rows. An engine that says quantized = True (the stack:
its CAN rounds wheel speeds and commands) gets the coarse step `fd_step_coarse` and stops refining at
relative steps of `xtol_coarse` (0.1 %: far inside its confidence intervals; halves the stack's runs), the
others `fd_step` and scipy's default tolerances.
For an engine that runs one parameter set at a time (the lockstep stack) a coarse grid (`grid` values per
parameter) is run instead and its best point refined with at most `refine_nfev` further evaluations (each
one is a full stack simulation).

Confidence: the Gauss-Newton covariance sigma^2 (J^T J)^-1 at the optimum (sigma^2 = SSR / (n - p)),
inflated by n / n_eff for the autocorrelation of the residuals (10 Hz trajectory errors are far from
independent; n_eff per trace and channel from the integrated autocorrelation time, effective_samples()).
So when the model's error is a slow, structural misfit the interval says how little the data pin the
parameter, instead of pretending every 0.1 s sample were independent. Reported as 1-sigma
and as a 95 % interval (+-1.96 sigma, clipped to the bounds); parameters that end at a bound are named,
and so are pairs whose estimates correlate beyond TIED_CORRELATION (the data fix a combination of them,
not each: e.g. S and the gain scale of linear + PI, whose loop gain is gain_scale / S). The covariance is
conditional on the recorded leader and the follower's measured path (which places the leader): their
own noise (errors in variables) is not in it, so with noisy data the intervals are optimistic.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from tools.realdata.models import FollowerEngine, LeaderTrace

BOUND_TOL = 1e-3   # fraction of the range: closer than this to a bound counts as "at the bound"
TIED_CORRELATION = 0.98   # |correlation| above which two parameters are reported as not separately identified


@dataclass
class FitOptions:
  speed_weight_s: float = 1.0    # s: weight of the speed residual (m/s) against the spacing residual (m)
  starts: int = 4                # local refinements from the best screened candidates (batched engines)
  screen: int = 64               # candidates screened in one batched run
  grid: int = 3                  # values per parameter of the coarse grid (unbatched engines)
  refine_nfev: int = 4           # further evaluations refining the best grid point (unbatched engines)
  fd_step: float = 1e-5          # forward-difference step, fraction of each parameter's range (smooth engines)
  fd_step_coarse: float = 0.03   # same for quantized engines (the stack's CAN quantisation makes tiny steps noise)
  xtol: float = 1e-8             # least_squares' xtol and ftol (smooth engines: scipy's defaults)
  xtol_coarse: float = 1e-3      # same for quantized engines: their output is piecewise constant below ~0.1 %
                                 # steps, so shrinking the trust region further only costs runs (each seconds)
  max_nfev: int = 100            # per local refinement
  seed: int = 0

  def validate(self) -> None:
    if not (np.isfinite(self.speed_weight_s) and self.speed_weight_s >= 0):
      raise ValueError(f"speed_weight_s = {self.speed_weight_s!r}: expected a number >= 0")
    for name in ("xtol", "xtol_coarse"):
      if not (np.isfinite(getattr(self, name)) and 0 < getattr(self, name) < 1):
        raise ValueError(f"{name} = {getattr(self, name)!r}: expected a number in (0, 1)")
    for name in ("starts", "screen", "grid", "max_nfev"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"{name} = {getattr(self, name)!r}: expected an integer >= 1")


@dataclass
class FitResult:
  model: str
  params: dict[str, float]
  std: dict[str, float]
  ci95: dict[str, list[float]]
  at_bound: list[str]
  rmse_spacing_m: float
  rmse_speed_mps: float
  cost: float
  n_samples: int
  n_eff: float
  evaluations: int               # parameter sets simulated
  wall_s: float
  simulated: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list, repr=False)  # per trace
  tied: list = field(default_factory=list)    # [name, name, correlation]: pairs the data cannot separate
  extra: dict = field(default_factory=dict)
  runs: int = 0                   # engine calls (a batched engine simulates many parameter sets per call)

  def to_json(self) -> dict:
    out = {**{k: _num(v) for k, v in self.params.items()},
           "rmse_spacing_m": _num(self.rmse_spacing_m), "rmse_speed_mps": _num(self.rmse_speed_mps),
           "std": {k: _num(v) for k, v in self.std.items()},
           "ci95": {k: [_num(x) for x in v] for k, v in self.ci95.items()},
           "at_bound": self.at_bound, "tied": self.tied,
           "confidence": "jacobian covariance, inflated for autocorrelated residuals",
           "min_spacing_sim_m": _num(min(float(np.min(s)) for s, _ in self.simulated)) if self.simulated else None,
           "n_samples": self.n_samples, "n_eff": _num(self.n_eff), "evaluations": self.evaluations,
           "runs": self.runs, "wall_s": round(self.wall_s, 2)}
    out.update(self.extra)
    return out


def _num(x: float) -> float | None:
  x = float(x)
  return round(x, 6) if np.isfinite(x) else None


class _Objective:
  """Residuals of parameter sets over the traces, counting engine evaluations (parameter sets) and runs (calls)."""

  def __init__(self, engine: FollowerEngine, traces: list[LeaderTrace], w: float, lo: np.ndarray, hi: np.ndarray,
               rel_step: float):
    self.engine, self.traces, self.w = engine, traces, w
    self.lo, self.hi, self.rel_step = lo, hi, rel_step
    self.evaluations = self.runs = 0

  def residuals(self, theta: np.ndarray) -> np.ndarray:
    """theta (B, P) -> residuals (B, R)."""
    theta = np.atleast_2d(theta)
    if self.engine.batched:
      out = [self._one_batch(theta, tr) for tr in self.traces]
      self.runs += len(self.traces)
    else:
      out = [np.concatenate([self._one_batch(th[None, :], tr) for th in theta]) for tr in self.traces]
      self.runs += len(self.traces) * theta.shape[0]
    self.evaluations += theta.shape[0]
    return np.concatenate(out, axis=1)

  def _one_batch(self, theta: np.ndarray, tr: LeaderTrace) -> np.ndarray:
    s, v = self.engine.simulate(theta, tr)
    r = np.concatenate([s - tr.spacing, self.w * (v - tr.speed)], axis=1)
    return np.where(np.isfinite(r), r, 1e3)   # a diverged run is a bad fit, not a crash


class _Refinement:
  """fun and jac of one local refinement, evaluating through `rows` (theta (B, P) -> residuals (B, R)): the
  objective itself, or a _Batcher shared with the other starts. For a batched engine fun(x) simulates x and its
  forward-difference points together and keeps the Jacobian for the jac(x) that follows an accepted step."""

  def __init__(self, obj: _Objective, rows=None):
    self.obj, self.rows = obj, rows or obj.residuals
    self._cache: dict[bytes, tuple[np.ndarray, np.ndarray | None]] = {}

  def _evaluate(self, x: np.ndarray, with_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
    key = np.asarray(x, float).tobytes()
    hit = self._cache.get(key)
    if hit is not None and (hit[1] is not None or not with_jac):
      return hit
    o = self.obj
    h = o.rel_step * (o.hi - o.lo)
    h = np.where(x + h > o.hi, -h, h)   # step inward at the upper bound
    if o.engine.batched:
      r = self.rows(np.vstack([x[None, :], x[None, :] + np.diag(h)]))
      r0, jac = r[0], ((r[1:] - r[0][None, :]) / h[:, None]).T
    elif with_jac:
      r0 = hit[0] if hit is not None else self.rows(x[None, :])[0]
      jac = ((self.rows(x[None, :] + np.diag(h)) - r0[None, :]) / h[:, None]).T
    else:
      r0, jac = self.rows(x[None, :])[0], None
    self._cache = {key: (r0, jac)}
    return r0, jac

  def fun(self, x: np.ndarray) -> np.ndarray:
    return self._evaluate(x, False)[0]

  def jac(self, x: np.ndarray) -> np.ndarray:
    return self._evaluate(x, True)[1]


class _Batcher:
  """The starts' refinements side by side, one thread each (for control flow only: one runs at a time): their
  requests wait until every live refinement has one, then all go to the engine in ONE run. A run of the stack
  costs about the same for 1 or 20 rows, so 4 starts cost about what the longest one does alone. Each row's
  result does not depend on the rows beside it, so the fit is the same as running the starts one by one."""

  def __init__(self, residuals, n: int):
    self._residuals, self._live, self._pending = residuals, n, []
    self._cv = threading.Condition()

  def __call__(self, theta: np.ndarray) -> np.ndarray:
    slot: dict = {}
    with self._cv:
      self._pending.append((theta, slot))
      self._run_if_all_wait()
      while not slot:
        self._cv.wait()
    if "error" in slot:
      raise slot["error"]
    return slot["r"]

  def done(self) -> None:
    with self._cv:
      self._live -= 1
      self._run_if_all_wait()

  def _run_if_all_wait(self) -> None:   # the lock is held
    if not self._pending or len(self._pending) < self._live:
      return
    batch, self._pending = self._pending, []
    try:
      r = self._residuals(np.vstack([t for t, _ in batch]))
      i = 0
      for t, slot in batch:
        slot["r"], i = r[i:i + len(t)], i + len(t)
    except Exception as e:   # noqa: BLE001 (handed to every waiting refinement, which raises it)
      for _, slot in batch:
        slot["error"] = e
    self._cv.notify_all()


def _refine(obj: _Objective, starts: list[np.ndarray], nfev: int, tol: float = 1e-8) -> list:
  """least_squares from each start (None where it failed), the starts' evaluations batched together."""
  from scipy.optimize import least_squares
  lo, hi = obj.lo, obj.hi
  results: list = [None] * len(starts)
  errors: list = []
  batcher = _Batcher(obj.residuals, len(starts)) if obj.engine.batched and len(starts) > 1 else None

  def one(j: int) -> None:
    ref = _Refinement(obj, batcher)
    try:
      results[j] = least_squares(ref.fun, np.clip(starts[j], lo, hi), jac=ref.jac, bounds=(lo, hi),
                                 x_scale=hi - lo, method="trf", max_nfev=nfev, xtol=tol, ftol=tol)
    except (ValueError, np.linalg.LinAlgError):
      pass    # this start failed (e.g. a singular step): the others and the screened best remain
    except BaseException as e:   # noqa: BLE001 (an engine error: raised in the caller, not lost in a thread)
      errors.append(e)
    finally:
      if batcher is not None:
        batcher.done()

  if batcher is None:
    for j in range(len(starts)):
      one(j)
  else:
    threads = [threading.Thread(target=one, args=(j,), daemon=True) for j in range(len(starts))]
    for th in threads:
      th.start()
    for th in threads:
      th.join()
  if errors:
    raise errors[0]
  return results


def _candidates(engine: FollowerEngine, n: int, seed: int) -> np.ndarray:
  from scipy.stats import qmc  # scipy loads in ~1 s: not on the CLI's bad-input path
  lo = np.array([p.lower for p in engine.params])
  hi = np.array([p.upper for p in engine.params])
  log = np.array([p.log for p in engine.params])
  u = qmc.LatinHypercube(d=len(lo), seed=seed).random(n)
  lin = lo + u * (hi - lo)
  lg = np.exp(np.log(np.maximum(lo, 1e-9)) + u * (np.log(hi) - np.log(np.maximum(lo, 1e-9))))
  typical = np.array([p.typical for p in engine.params])
  return np.vstack([typical, np.where(log, lg, lin)])


def _grid(engine: FollowerEngine, n: int) -> np.ndarray:
  axes = []
  for p in engine.params:
    if p.log:
      axes.append(np.geomspace(p.lower, p.upper, n + 2)[1:-1])
    else:
      axes.append(np.linspace(p.lower, p.upper, n + 2)[1:-1])
  mesh = np.meshgrid(*axes, indexing="ij")
  return np.stack([m.ravel() for m in mesh], axis=1)


def effective_samples(r: np.ndarray) -> float:
  """n / (1 + 2 sum_k rho_k), the autocorrelation rho_k of r summed up to its first negative lag (the
  initial-positive-sequence estimate of the integrated autocorrelation time)."""
  n = len(r)
  r = r - r.mean()
  den = float(np.dot(r, r))
  if n < 3 or den <= 0:
    return float(n)
  f = np.fft.rfft(r, 2 * n)
  acf = np.fft.irfft(f * np.conj(f))[:n] / den
  neg = np.flatnonzero(acf[1:] < 0)
  stop = int(neg[0]) + 1 if neg.size else n
  return float(n / max(1.0 + 2.0 * float(np.sum(acf[1:stop])), 1.0))


def _confidence(obj: _Objective, x: np.ndarray, n_traces_channels: list[np.ndarray]):
  ref = _Refinement(obj)
  J = ref.jac(x)
  r = ref.fun(x)
  n, p = r.size, x.size
  n_eff = sum(effective_samples(c) for c in n_traces_channels) if n_traces_channels else float(n)
  sigma2 = float(np.dot(r, r)) / max(n - p, 1)
  cov = sigma2 * np.linalg.pinv(J.T @ J) * (n / max(n_eff, 1.0))
  std = np.sqrt(np.maximum(np.diag(cov), 0.0))
  with np.errstate(invalid="ignore", divide="ignore"):
    corr = cov / np.outer(std, std)
  return std, n_eff, np.nan_to_num(corr)


def calibrate(engine: FollowerEngine, traces: list[LeaderTrace], options: FitOptions | None = None) -> FitResult:
  """Fit `engine` to the follower in `traces` (see the module docstring)."""
  opt = options or FitOptions()
  opt.validate()
  if not traces:
    raise ValueError("no good stretch of data to calibrate on")
  t_start = time.monotonic()
  lo = np.array([p.lower for p in engine.params], float)
  hi = np.array([p.upper for p in engine.params], float)
  names = [p.name for p in engine.params]
  quantized = bool(getattr(engine, "quantized", False))
  rel_step, tol = (opt.fd_step_coarse, opt.xtol_coarse) if quantized else (opt.fd_step, opt.xtol)
  obj = _Objective(engine, traces, opt.speed_weight_s, lo, hi, rel_step)
  if engine.batched:
    cands = _candidates(engine, opt.screen, opt.seed)
    nfev, n_starts = opt.max_nfev, opt.starts
  else:
    cands = _grid(engine, opt.grid)
    nfev, n_starts = opt.refine_nfev, 1
  cost0 = 0.5 * np.sum(obj.residuals(cands) ** 2, axis=1)
  order = np.argsort(cost0)
  best_x, best_cost = cands[order[0]], float(cost0[order[0]])
  for res in _refine(obj, [cands[i] for i in order[:n_starts]], nfev, tol):
    if res is not None and res.cost < best_cost:
      best_x, best_cost = res.x, float(res.cost)

  sims = [engine.simulate(best_x[None, :], tr) for tr in traces]
  obj.evaluations += 1
  obj.runs += len(traces)
  es = np.concatenate([s[0] - tr.spacing for (s, _), tr in zip(sims, traces)])
  ev = np.concatenate([v[0] - tr.speed for (_, v), tr in zip(sims, traces)])
  channels = [s[0] - tr.spacing for (s, _), tr in zip(sims, traces)] + \
             [v[0] - tr.speed for (_, v), tr in zip(sims, traces)]
  std, n_eff, corr = _confidence(obj, best_x, channels)
  tied = [[names[a], names[b], round(float(corr[a, b]), 4)] for a in range(len(names)) for b in range(a + 1, len(names))
          if abs(corr[a, b]) > TIED_CORRELATION]
  span = hi - lo
  at_bound = [n for n, x, a, b, w in zip(names, best_x, lo, hi, span) if x - a < BOUND_TOL * w or b - x < BOUND_TOL * w]
  ci = {n: [float(max(x - 1.96 * s, a)), float(min(x + 1.96 * s, b))]
        for n, x, s, a, b in zip(names, best_x, std, lo, hi)}
  return FitResult(engine.name, dict(zip(names, map(float, best_x))), dict(zip(names, map(float, std))), ci, at_bound,
                   float(np.sqrt(np.mean(es ** 2))), float(np.sqrt(np.mean(ev ** 2))), best_cost, int(es.size),
                   float(n_eff), obj.evaluations, time.monotonic() - t_start,
                   [(s[0], v[0]) for s, v in sims], tied=tied, runs=obj.runs)
