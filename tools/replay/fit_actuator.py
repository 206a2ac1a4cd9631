"""Fit the paper's gb2accel map from a drive: a_ego = c * gb (per sign when the data asks for it:
when separate slopes for gas and brake explain it clearly better).

Samples: engaged, in pid state. Acceleration: the simulator's ground truth when the log has it,
else carState.aEgo. The response lags the command (pipeline + actuator), so the fit searches the
delay (0-1 s) that explains the data best. compute_gb's S = c makes the car "perfect"; the paper's
strong actuator (S < c) damps oscillations: the recommendation is S = c / STRONG_MARGIN.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

MAX_LAG_S = 1.0
STRONG_MARGIN = 1.2      # the strength ratio the simulator shows damping with
PER_SIGN_GAIN = 0.8      # fit per sign when that cuts the rms residual below 80% of the one-slope fit
MIN_SAMPLES = 200


@dataclass
class ActuatorFit:
  c: float                 # m/s^2 per unit gb (both signs)
  c_pos: float
  c_neg: float
  per_sign: bool
  lag_s: float
  residual_rms_mps2: float
  r2: float
  samples: int
  recommended_S_perfect: float
  recommended_S_strong: float

  def as_dict(self) -> dict:
    return asdict(self)


def _through_origin(x: np.ndarray, y: np.ndarray) -> float:
  den = float(np.dot(x, x))
  return float(np.dot(x, y) / den) if den > 0 else float("nan")


def fit_actuator(t: np.ndarray, gb: np.ndarray, accel: np.ndarray, valid: np.ndarray) -> ActuatorFit:
  dt = float(np.median(np.diff(t)))
  best = None
  for lag in range(int(MAX_LAG_S / dt) + 1):
    x = gb[: len(gb) - lag] if lag else gb
    y = accel[lag:]
    m = valid[: len(valid) - lag] & np.isfinite(x) & np.isfinite(y) & (np.abs(x) > 1e-3)
    if m.sum() < MIN_SAMPLES:
      continue
    c = _through_origin(x[m], y[m])
    res = y[m] - c * x[m]
    sse = float(np.dot(res, res))
    if best is None or sse < best[0]:
      best = (sse, lag, x[m], y[m], c)
  if best is None:
    raise ValueError(f"fewer than {MIN_SAMPLES} engaged samples with a command: nothing to fit "
                     "(was the stack engaged in this drive?)")
  _, lag, x, y, c = best
  pos, neg = x > 0, x < 0
  c_pos = _through_origin(x[pos], y[pos]) if pos.sum() >= 10 else c
  c_neg = _through_origin(x[neg], y[neg]) if neg.sum() >= 10 else c
  res_one = y - c * x
  res_two = y - np.where(x > 0, c_pos, c_neg) * x
  per_sign = float(np.sqrt(np.mean(res_two ** 2))) < PER_SIGN_GAIN * float(np.sqrt(np.mean(res_one ** 2)))
  res = res_two if per_sign else res_one
  r2 = 1.0 - float(np.dot(res, res)) / max(float(np.dot(y - y.mean(), y - y.mean())), 1e-12)
  return ActuatorFit(c, c_pos, c_neg, bool(per_sign), lag * dt, float(np.sqrt(np.mean(res ** 2))), r2, int(len(x)),
                     c, c / STRONG_MARGIN)


def fit_from_table(table: dict) -> ActuatorFit:
  accel = table.get("sim_a_true_mps2", table["a_ego_mps2"])
  valid = (table["enabled"] > 0.5) & (table["long_control_state"] == 1)
  return fit_actuator(table["t_s"], table["gb"], accel, valid)
