"""The compiled kernel (tools/sim/batch/kernel.py) against engine.Chunk (NumPy), bit for bit, and the numba
overloads of the numeric.py helpers against NumPy's element semantics. test_batch.py holds both engines' paths
equal to the lockstep engine. The first run compiles (cached in __pycache__ afterwards, see the README)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from selfdrive.common import numeric
from selfdrive.common.numeric_jit import _sources, _tree, kernel
from tools.sim.batch import PlatoonMember, simulate
from tools.sim.lockstep import VehicleConfig
from tools.sim.scenarios import make_scenario
from tools.sim.simulated_civic import ActuatorModel, RadarModel


@kernel
def _helpers(x, y, z, c, table_x, table_y):
  out = np.empty((len(x), 9))
  for r in range(len(x)):
    out[r, 0] = numeric.maximum(x[r], y[r])
    out[r, 1] = numeric.minimum(x[r], y[r])
    out[r, 2] = numeric.clip(x[r], y[r], z[r])
    out[r, 3] = numeric.where(c[r], x[r], y[r])
    out[r, 4] = numeric.sign(x[r])
    out[r, 5] = numeric.sqrt(x[r])
    out[r, 6] = numeric.interp(x[r], table_x, table_y)
    out[r, 7] = numeric.f32(x[r])
    out[r, 8] = numeric.isfinite(x[r]) + 2 * numeric.isnan(x[r]) + 4 * numeric.logical_not(c[r])
  return out


def test_the_overloads_compute_what_numpy_computes_per_element():
  rng = np.random.default_rng(1)
  x = np.concatenate([rng.normal(0, 3, 200), [np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, 2.0, 4.0, -1.0, 5.0]])
  y = np.concatenate([rng.normal(0, 3, 200), [1.0, np.nan, 0.0, -0.0, 0.0, 1.0, 2.0, np.nan, np.inf, 5.0]])
  z = y + np.abs(rng.normal(0, 2, len(y)))
  c = rng.random(len(x)) < 0.5
  bp, v = np.array([-1.0, 0.0, 1.0, 2.0, 4.0]), np.array([3.0, -1.0, 0.5, 0.5, 7.0])
  got = _helpers(x, y, z, c, bp, v)
  with np.errstate(invalid="ignore"):
    want = np.stack([np.maximum(x, y), np.minimum(x, y), np.clip(x, y, z), np.where(c, x, y), np.sign(x), np.sqrt(x),
                     np.interp(x, bp, v), x.astype(np.float32).astype(float),
                     np.isfinite(x) + 2 * np.isnan(x) + 4 * ~c], axis=1)
  assert np.array_equal(got, want, equal_nan=True)
  # the helpers take tables as tuples too (the module constants)
  assert _helpers(x[:3], y[:3], z[:3], c[:3], tuple(bp), tuple(v))[:, 6].tolist() == np.interp(x[:3], bp, v).tolist()


def _same(a, b) -> bool:
  """Metrics equal bit for bit (NaN equal to NaN)."""
  if isinstance(a, float) and isinstance(b, float):
    return a == b or (math.isnan(a) and math.isnan(b))
  return a == b


class _Broken:
  disturbance_end = 5.0

  def speed(self, t):
    return 20.0 if t < 3.0 else math.nan


def test_the_kernel_equals_the_numpy_tick_bit_for_bit():
  """Every configuration the kernel covers: both linear variants, PI and PIF, gain tables of other lengths, S,
  actuator strength / lag / delay, radar noise (seeded), initial gaps and speeds, a collision, a NaN lead, a stop."""
  osc = make_scenario("oscillation", t_start=2.0, hold_s=2.0, accel=1.0, decel=1.0)
  stop = make_scenario("stop-and-go", v0=8.0, t_start=2.0, decel=2.0, stand_s=1.0, accel=2.0)
  members = [
    PlatoonMember(osc, [VehicleConfig(), VehicleConfig(overrides={"computeGbScale": 2.5, "controller": "pif"}),
                        VehicleConfig(overrides={"plannerParams.linearVariant": "paper"}),
                        VehicleConfig(overrides={"longitudinalTuning.kpBP": [0.0, 20.0],
                                                 "longitudinalTuning.kpV": [1.5, 0.7]})]),
    PlatoonMember(stop, [VehicleConfig("linear", "kp_x2", actuator=ActuatorModel(1.2, 0.3, 0.1)),
                         VehicleConfig(actuator=ActuatorModel(0.7, 0.0, 0.25))] * 2),
    PlatoonMember(osc, [VehicleConfig(radar=RadarModel(0.5, 0.2, 0.1))] * 3, seed=4),
    PlatoonMember(osc, [VehicleConfig()] * 2, initial_gaps_m=[30.0, 0.5], initial_speeds_mps=[25.0, 35.0]),
    PlatoonMember(_Broken(), [VehicleConfig()] * 2),
  ]
  compiled = simulate(members, 16.0, workers=1, kernel="numba")
  numpy = simulate(members, 16.0, workers=1, kernel="numpy")
  assert compiled.kernels == ["numba"] and numpy.kernels == ["numpy"]
  for b, (mc, mn) in enumerate(zip(compiled.metrics, numpy.metrics)):
    for i, (fc, fn) in enumerate(zip(mc, mn), start=1):
      bad = {k: (fc[k], fn[k]) for k in fn if not _same(fc[k], fn[k])}
      assert not bad, f"member {b + 1}, follower {i}: {bad}"
  assert compiled.collision == numpy.collision == [False, False, False, True, False]
  assert compiled.diverged[4] and not any(compiled.diverged[:3])


def test_kernel_choice_is_explicit():
  osc = make_scenario("oscillation")
  mixed = [PlatoonMember(osc, [VehicleConfig()]), PlatoonMember(osc, [VehicleConfig("idm")])]
  assert simulate(mixed, 1.0, workers=1).kernels == ["numpy"]                       # auto: NumPy where needed
  assert simulate(mixed[:1], 1.0, workers=1).kernels == ["numba"]
  assert simulate(mixed[:1], 1.0, workers=1, traces=True).kernels == ["numpy"]     # traces: NumPy
  with pytest.raises(ValueError, match=r"^kernel 'numba' does not cover member 2, follower 1: planner idm: use "):
    simulate(mixed, 1.0, workers=1, kernel="numba")
  with pytest.raises(ValueError, match=r"^kernel: 'fast'; expected one of auto, numba, numpy$"):
    simulate(mixed, 1.0, workers=1, kernel="fast")


def test_the_compile_cache_is_stamped_by_every_source_the_kernel_runs():
  """numba alone checks only kernel.py; an edit of longcontrol.py (or a table in values.py) must recompile."""
  from tools.sim.batch.kernel import run_linear
  seen = {run_linear.py_func}
  _tree(run_linear.py_func, seen)
  names = {f.__name__ for f in seen}
  assert {"vehicle_ticks", "long_control_step", "pid_step", "linear_acc_update", "speed_filter", "track_step",
          "motion_step", "quantize", "metric_step"} <= names
  files = {p.rsplit("/", 3)[-1] for p in _sources(seen)}
  assert {"longcontrol.py", "pid.py", "linear_acc.py", "values.py", "numeric.py", "numeric_jit.py"} <= files
