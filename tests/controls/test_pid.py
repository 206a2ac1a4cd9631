"""PI/PIF: terms, gain schedules, anti-windup acceptance rule, freeze, unwind, vectorization."""
import numpy as np
import pytest

from selfdrive.controls.lib.pid import PIDController


def test_terms_and_gain_schedule():
  pid = PIDController(([0.0, 10.0], [1.0, 3.0]), ([0.0, 10.0], [0.5, 1.5]), k_f=2.0, rate=100)
  out = pid.update(setpoint=6.0, measurement=5.0, speed=5.0, feedforward=0.25)
  assert pid.p == pytest.approx(2.0)            # kp(5) = 2, e = 1
  assert pid.i == pytest.approx(1.0 * 1.0 / 100)  # ki(5) = 1, dt = 0.01
  assert pid.f == pytest.approx(0.5)
  assert out == pytest.approx(2.0 + 0.01 + 0.5)


def test_integrator_stops_when_pushing_into_the_positive_limit():
  pid = PIDController(1.0, 10.0, pos_limit=1.0, neg_limit=-1.0, rate=100)
  for _ in range(200):
    out = pid.update(5.0, 0.0)  # huge error: output saturated
  assert out == 1.0
  assert pid.i == 0.0  # never accepted: control > pos_limit and i >= 0


def test_integrator_accepted_when_it_moves_away_from_the_limit():
  pid = PIDController(1.0, 10.0, pos_limit=1.0, neg_limit=-1.0, rate=100)
  pid.i = -1.0
  pid.update(5.0, 0.0)   # saturated high, but the new i (-0.5) < 0: accepted, it moves toward the error's sign
  assert pid.i == pytest.approx(-1.0 + 5.0 * 10.0 / 100)
  pid.update(5.0, 0.0)   # the new i would be 0.0 (not < 0) while saturated: rejected
  assert pid.i == pytest.approx(-0.5)


def test_integrator_stops_at_negative_limit():
  pid = PIDController(1.0, 10.0, pos_limit=1.0, neg_limit=-1.0, rate=100)
  for _ in range(100):
    pid.update(-5.0, 0.0)
  assert pid.i == 0.0 and pid.control == -1.0


def test_freeze_and_override_unwind():
  pid = PIDController(1.0, 1.0, rate=100)
  pid.i = 0.3
  pid.update(1.0, 0.0, freeze_integrator=True)
  assert pid.i == 0.3
  pid.update(1.0, 0.0, override=True)
  assert pid.i == pytest.approx(0.3 - 0.3 / 100)
  pid.i = -0.2
  pid.update(1.0, 0.0, override=True)
  assert pid.i == pytest.approx(-0.2 + 0.3 / 100)


def test_scale_applies_before_limits():
  pid = PIDController(1.0, 0.0, pos_limit=0.6, neg_limit=-1.0, scale=3.0)
  assert pid.update(1.5, 0.0) == pytest.approx(0.5)
  assert pid.update(3.0, 0.0) == pytest.approx(0.6)


def test_vectorized_equals_scalar_loop():
  rng = np.random.default_rng(0)
  sp, meas, ff = rng.normal(0, 2, (3, 50, 8))
  speed = rng.uniform(0, 40, 8)
  gains = (([0, 5, 35], [1.2, 0.8, 0.5]), ([0, 35], [0.18, 0.12]))
  vec = PIDController(*gains, k_f=1.0, pos_limit=0.6, neg_limit=-1.0, scale=3.0)
  scal = [PIDController(*gains, k_f=1.0, pos_limit=0.6, neg_limit=-1.0, scale=3.0) for _ in range(8)]
  for k in range(50):
    v_out = vec.update(sp[k], meas[k], speed=speed, feedforward=ff[k], freeze_integrator=np.arange(8) == 3)
    s_out = [c.update(float(sp[k, j]), float(meas[k, j]), speed=float(speed[j]), feedforward=float(ff[k, j]),
                      freeze_integrator=(j == 3)) for j, c in enumerate(scal)]
    np.testing.assert_allclose(v_out, s_out, rtol=0, atol=1e-12)
  np.testing.assert_allclose(vec.i, [c.i for c in scal], atol=1e-12)
