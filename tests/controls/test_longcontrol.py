"""Algorithm 1 and 2 against hand-computed sequences; LongControl states, gb, vectorization."""
import numpy as np
import pytest

from selfdrive.car.honda.interface import CarInterface
from selfdrive.controls.lib.longcontrol import OFF, PID, STARTING, STOPPING, LongControl, v_pid_linear
from selfdrive.controls.lib.planners.base import interpolate_plan


def test_algorithm1_accel_limited_ramp():
  v_pid, seq = 10.0, []
  for _ in range(3):
    v_pid = v_pid_linear(v_pid, v_ego=10.0, v_target=12.0, a_max=1.0, a_min=-1.0, dt=0.01, overshoot_allowance=2.0)
    seq.append(v_pid)
  assert seq == pytest.approx([10.01, 10.02, 10.03])
  # within one step of the target: v_pid = v_target
  assert v_pid_linear(10.0, 10.0, 10.004, 1.0, -1.0, 0.01, 2.0) == 10.004


def test_algorithm1_overshoot_allowance():
  # v_pid 13 > v_ego + 2 and the target is below it: v_pid = max(11, 12) = 12, then one limited step down
  assert v_pid_linear(13.0, 10.0, 11.0, 1.0, -1.0, 0.01, 2.0) == pytest.approx(11.99)
  # v_pid 7 < v_ego - 2 and the target is above: v_pid = min(9, 8) = 8, then one step up
  assert v_pid_linear(7.0, 10.0, 9.0, 1.0, -1.0, 0.01, 2.0) == pytest.approx(8.01)
  # outside the allowance but the target moves v_pid the same way: no jump
  assert v_pid_linear(13.0, 10.0, 14.0, 1.0, -1.0, 0.01, 2.0) == pytest.approx(13.01)


def test_algorithm2_hand_computed():
  v, a = interpolate_plan(20.0, 0.5, 1.5, 0.05, 0.2)
  assert a == pytest.approx(0.75)
  assert v == pytest.approx(20.0 + 0.05 * (0.75 + 0.5) / 2)  # 20.03125
  v, a = interpolate_plan(20.0, 0.5, 1.5, 0.2, 0.2)
  assert (v, a) == pytest.approx((20.2, 1.5))


def _cp(planner="linear", preset="default", **ov):
  return CarInterface.get_params(preset=preset, planner=planner, overrides=ov)


def _step(lc, active=True, v_ego=20.0, v_target=20.0, a_target=0.0, v_start=20.0, a_start=0.0, plan_age=0.0,
          gas=False, brake=False, standstill=False):
  return lc.update(active, v_ego, brake, gas, standstill, False, v_target, a_target, v_start, a_start,
                   -3.5, 2.0, plan_age)


def test_algorithm2_in_longcontrol_and_pif_feedforward():
  lc = LongControl(_cp("mpc"))
  out = _step(lc, v_ego=20.0, v_target=20.3, a_target=1.5, v_start=20.0, a_start=0.5, plan_age=0.05)
  assert out.v_pid == pytest.approx(20.03125)
  assert out.a_pid == pytest.approx(0.75)
  assert out.f == pytest.approx(0.75)   # k_f0 = 1
  # plan older than dt_p: no extrapolation
  out = _step(lc, v_ego=20.0, v_target=20.3, a_target=1.5, v_start=20.0, a_start=0.5, plan_age=0.7)
  assert out.a_pid == pytest.approx(1.5)


def test_pi_has_no_feedforward_and_gb_is_control_over_s():
  for preset, S in (("default", 3.0), ("stock", 4.8), ("slow", 5.0)):
    lc = LongControl(_cp("linear", preset))
    out = _step(lc, v_ego=20.0, v_target=20.5, a_target=2.0)
    assert out.f == 0.0
    assert out.control == pytest.approx(out.p + out.i)
    assert out.gb == pytest.approx(out.control / S)


def test_states_off_pid_stopping_starting():
  lc = LongControl(_cp("mpc"))
  assert _step(lc, active=False).state == OFF
  assert _step(lc).state == PID
  # the transition reads the previous step's v_pid (openpilot's order): one step to bring it down
  out = _step(lc, v_ego=0.3, v_target=0.1, a_target=-0.5, v_start=0.1, a_start=-0.5, plan_age=0.2)
  assert out.state == PID and out.v_pid < 0.31
  out = _step(lc, v_ego=0.3, v_target=0.1, a_target=-0.5, v_start=0.1, a_start=-0.5, plan_age=0.2)
  assert out.state == STOPPING
  gb0 = out.gb
  out = _step(lc, v_ego=0.2, v_target=0.1, a_target=-0.5, v_start=0.1, a_start=-0.5, plan_age=0.2)
  assert out.gb == pytest.approx(gb0 - 0.2 / 100)   # brake ramps at 0.2 /s while stopping
  for _ in range(400):
    out = _step(lc, v_ego=0.0, v_target=0.0, a_target=-0.5, v_start=0.0, a_start=-0.5, plan_age=0.2, standstill=True)
  assert out.gb == pytest.approx(-0.5, abs=0.003)   # holds at least BRAKE_STOPPING_TARGET
  out = _step(lc, v_ego=0.0, v_target=1.0, a_target=0.5, v_start=0.0, a_start=0.5, standstill=True)
  assert out.state == STARTING
  for _ in range(100):
    out = _step(lc, v_ego=0.0, v_target=1.0, a_target=0.5, v_start=0.0, a_start=0.5, standstill=True)
    if out.state == PID:
      break
  assert out.state == PID  # back to pid once the brake is released past -0.2


def test_gas_pressed_zero_command_and_reset():
  lc = LongControl(_cp("linear"))
  for _ in range(50):
    _step(lc, v_ego=20.0, v_target=22.0)
  assert lc.pid.i != 0.0
  out = _step(lc, v_ego=20.0, v_target=22.0, gas=True)
  assert out.gb == 0.0 and lc.pid.i == 0.0 and out.v_pid == 20.0


def test_brake_rising_to_stop_below_half_mps():
  lc = LongControl(_cp("linear"))
  _step(lc, v_ego=0.4)
  assert _step(lc, v_ego=0.4, brake=True).state == STOPPING


def test_vectorized_longcontrol_equals_scalar():
  CP = _cp("mpc", "fast")
  n = 6
  rng = np.random.default_rng(3)
  vec = LongControl(CP, v_ego=np.zeros(n))
  vec.state = np.zeros(n, dtype=int)
  vec.last_output_gb = np.zeros(n)
  scal = [LongControl(CP) for _ in range(n)]
  v_ego = rng.uniform(0, 30, n)
  for k in range(300):
    v_ego = np.maximum(v_ego + rng.normal(0, 0.05, n), 0.0)
    v_tgt = v_ego + rng.normal(0, 1, n)
    a_tgt = rng.normal(0, 1, n)
    active = np.arange(n) != (k // 50) % n
    gas = (np.arange(n) == 2) & (k % 40 < 5)
    o = vec.update(active, v_ego, np.zeros(n, bool), gas, v_ego < 0.01, np.zeros(n, bool), v_tgt, a_tgt,
                   v_ego, a_tgt * 0.5, -3.5, 2.0, (k % 5) * 0.01)
    for j, lc in enumerate(scal):
      s = lc.update(bool(active[j]), float(v_ego[j]), False, bool(gas[j]), bool(v_ego[j] < 0.01), False,
                    float(v_tgt[j]), float(a_tgt[j]), float(v_ego[j]), float(a_tgt[j] * 0.5), -3.5, 2.0,
                    (k % 5) * 0.01)
      assert o.gb[j] == pytest.approx(s.gb, abs=1e-12)
      assert o.state[j] == s.state
      assert o.p[j] == pytest.approx(s.p, abs=1e-12) and o.i[j] == pytest.approx(s.i, abs=1e-12)
