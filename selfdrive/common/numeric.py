"""Element-wise helpers that take Python scalars or NumPy arrays.

The control core (PID, LongControl, planners, vehicle model) is written with these instead of
if/else on values, so one implementation serves the lockstep simulator (scalars, where plain
Python is fastest) and the batch engine (arrays over a batch axis). Both paths give the same
numbers: the scalar branch computes exactly what NumPy computes for one element.
"""
from __future__ import annotations

import math

import numpy as np

_SCALARS = (int, float, bool, np.floating, np.integer, np.bool_)


def is_scalar(x) -> bool:
  return isinstance(x, _SCALARS)


def interp(x, xp, fp):
  """np.interp (clamped at the ends) for a scalar or an array x. With 2-D xp, fp (one table per element of x,
  as `table` stacks them) each element is interpolated in its own row, with np.interp's arithmetic."""
  if isinstance(xp, np.ndarray) and xp.ndim == 2:
    return _interp_rows(x, xp, fp)
  if is_scalar(x):
    if x <= xp[0]:
      return float(fp[0])
    n = len(xp)
    for i in range(1, n):
      if x < xp[i]:   # NumPy's own arithmetic (slope first), so scalar and array results are identical
        slope = (fp[i] - fp[i - 1]) / (xp[i] - xp[i - 1])
        return float(slope * (x - xp[i - 1]) + fp[i - 1])
    return float(fp[n - 1])
  return np.interp(x, xp, fp)


def _interp_rows(x, xp, fp):
  # np.interp per row: fp[0] at or below xp[0], slope * (x - xp[i-1]) + fp[i-1] on the first segment with x < xp[i],
  # fp[-1] beyond. Rows shorter than the widest are padded by `table` so that the padding changes nothing.
  out = fp[:, -1].copy()
  for i in range(xp.shape[1] - 1, 0, -1):
    slope = (fp[:, i] - fp[:, i - 1]) / (xp[:, i] - xp[:, i - 1])
    out = np.where(x < xp[:, i], slope * (x - xp[:, i - 1]) + fp[:, i - 1], out)
  return np.where(x <= xp[:, 0], fp[:, 0], out)


def table(bp, v):
  """A gain table (BP, V) as interp takes it: lists for one table (capnp lists, sequences); for a stack of
  tables (2-D arrays, one row per element, from tools/sim/batch) the arrays as they are."""
  if any(isinstance(x, np.ndarray) and x.ndim == 2 for x in (bp, v)):
    rows = max(x.shape[0] for x in (bp, v) if isinstance(x, np.ndarray) and x.ndim == 2)
    return (np.broadcast_to(np.asarray(bp, float), (rows, len(bp[0]) if np.ndim(bp) == 2 else len(bp))),
            np.broadcast_to(np.asarray(v, float), (rows, len(v[0]) if np.ndim(v) == 2 else len(v))))
  return list(map(float, bp)), list(map(float, v))


def param(x):
  """A numeric parameter: a float for one value, a float array for one value per element of a batch."""
  return np.asarray(x, dtype=float) if isinstance(x, np.ndarray) else float(x)


def clip(x, lo, hi):
  if is_scalar(x) and is_scalar(lo) and is_scalar(hi):
    return lo if x < lo else hi if x > hi else x
  return np.clip(x, lo, hi)


def where(cond, a, b):
  if is_scalar(cond):
    return a if cond else b
  return np.where(cond, a, b)


def maximum(a, b):
  if is_scalar(a) and is_scalar(b):
    return a if a >= b else b
  return np.maximum(a, b)


def minimum(a, b):
  if is_scalar(a) and is_scalar(b):
    return a if a <= b else b
  return np.minimum(a, b)


def logical_not(c):
  return (not c) if is_scalar(c) else np.logical_not(c)


def sign(x):
  if is_scalar(x):
    return float((x > 0) - (x < 0))
  return np.sign(x)


def sqrt(x):
  return math.sqrt(x) if is_scalar(x) else np.sqrt(x)


def isnan(x):
  return math.isnan(x) if is_scalar(x) else np.isnan(x)


def isfinite(x):
  return math.isfinite(x) if is_scalar(x) else np.isfinite(x)


def f32(x):
  """A value as it leaves a Float32 message field (log.capnp), back in float64 for the arithmetic."""
  if isinstance(x, np.ndarray):
    return x.astype(np.float32).astype(np.float64)
  return float(np.float32(x))
