"""MPC: the authors' grid, weights, terminal cost and lead rollout (REFERENCE §7); RTI vs converged;
compiled vs in-process vs IPOPT; closed-loop behaviour."""
import math

import numpy as np
import pytest

from selfdrive.controls.lib.drive_helpers import accel_limits
from selfdrive.controls.lib.planners.long_mpc import MpcPlanner, mpc_solver
from selfdrive.controls.lib.planners.mpc_problem import (
  GRIDS,
  PARAM_NAMES,
  build_nlp,
  casadi_function,
  compiled_solver,
)
from tests.controls.helpers import car_state, closed_loop, cp, lead

DT = 0.05
WEIGHTS = {"w_ttc": 5.0, "w_dist": 0.1, "w_accel": 10.0, "w_jerk": 20.0}


def params(v0=20.0, a0=0.0, x_lead=30.0, v_lead=20.0, a_lead=0.0, tau=1.3, jam=4.0, lam=1.5, B=9.81):
  p = {"v0": v0, "a0": a0, "x_lead0": x_lead, "v_lead0": v_lead, "a_lead0": a_lead, "tau": tau, "jam": jam,
       **WEIGHTS, "a_lead_tau": lam, "brake_decel": B}
  return [p[n] for n in PARAM_NAMES]


def hand_cost(grid, jerks, v0, a0, x_lead, v_lead, a_lead0, tau, jam, lam=1.5, B=9.81):
  """The ACADO form written out: running cost on nodes 0..N-1 (node 0's state terms are constants and
  left out, as in the solver), terminal cost on node N; f_k = 3 after the 5th interval on op10s."""
  def state_terms(x, v, a, xl, vl, f):
    s_des = jam + v * tau - (vl - v) * tau + (v * v - vl * vl) / (2 * B)
    gap = xl - x
    r_ttc = math.exp((s_des - gap) / ((math.sqrt(v + 0.5) + 0.1) / 0.3)) - 1
    r_dist = (s_des - gap) / (0.05 * v + 0.5)
    r_accel = a * (0.1 * v + 1)
    return f * (5.0 * r_ttc ** 2 + 0.1 * r_dist ** 2 + 10.0 * r_accel ** 2)
  x, v, a, t, xl, vl, cost = 0.0, v0, a0, 0.0, x_lead, v_lead, 0.0
  for k, dt in enumerate(grid.dts):
    f = 1.0 if grid.name == "paper" or k < 5 else 3.0
    if k > 0:
      cost += state_terms(x, v, a, xl, vl, f)
    j = jerks[k]
    cost += f * 20.0 * (j * (0.1 * v + 1)) ** 2
    a_l = a_lead0 * math.exp(-lam * t * t / 2)
    xl, vl = xl + vl * dt, max(vl + a_l * dt, 0.0)      # x with the OLD v_l, then v_l
    x, v, a, t = x + v * dt + a * dt ** 2 / 2 + j * dt ** 3 / 6, v + a * dt + j * dt ** 2 / 2, a + j * dt, t + dt
  return cost + state_terms(x, v, a, xl, vl, 1.0 if grid.name == "paper" else 3.0)


def test_grids_as_the_authors_ran_them():
  op = GRIDS["op10s"]
  assert op.dts == (0.2,) * 5 + (0.6,) * 15 and op.t[-1] == pytest.approx(10.0)
  assert op.weight_scale == (1.0,) * 5 + (3.0,) * 15 and op.terminal_scale == 3.0
  paper = GRIDS["paper"]
  assert paper.dts == (0.2,) * 10 and paper.t[-1] == pytest.approx(2.0)
  assert set(paper.weight_scale) == {1.0} and paper.terminal_scale == 1.0
  assert cp("mpc").plannerParams.mpcGrid == "op10s"


@pytest.mark.parametrize("grid", sorted(GRIDS))
def test_cost_is_the_acado_form_with_weights_terminal_cost_and_lead_rollout(grid):
  g = GRIDS[grid]
  nlp, _, _ = build_nlp(g)
  import casadi as ca
  f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"]])
  rng = np.random.default_rng(4)
  for _ in range(5):
    jerks = rng.normal(0, 0.5, g.n)
    args = dict(v0=20.0, a0=float(rng.normal(0, 0.5)), x_lead=float(rng.uniform(20, 40)), v_lead=6.0,
                a_lead0=-2.0, tau=1.3, jam=float(rng.uniform(2, 6)))   # the lead stops within the horizon
    p = params(args["v0"], args["a0"], args["x_lead"], args["v_lead"], args["a_lead0"], args["tau"], args["jam"])
    assert float(f(jerks, p)) == pytest.approx(hand_cost(g, jerks, **args), rel=1e-10)


def test_lead_rollout_uses_the_old_speed_and_stops_at_zero():
  _, rollout, _ = build_nlp(GRIDS["op10s"])
  x_lead = np.asarray(rollout(np.zeros(20), params(v0=10.0, x_lead=30.0, v_lead=1.0, a_lead=-2.0)))[3]
  # node 1: x = 30 + 1.0 * 0.2 (old v), v = 1.0 - 2.0 * 0.2 = 0.6 (a_l at t = 0)
  assert x_lead[1] == pytest.approx(30.2)
  # node 2: x = 30.2 + 0.6 * 0.2, v = 0.6 - 2 exp(-1.5 * 0.2^2 / 2) * 0.2 = 0.2118
  v2 = 0.6 - 2.0 * math.exp(-1.5 * 0.04 / 2) * 0.2
  assert x_lead[2] == pytest.approx(30.32)
  assert x_lead[3] == pytest.approx(30.32 + v2 * 0.2)
  # then v_l would go negative: it stays 0 and the lead stands still
  assert np.all(np.diff(x_lead[3:]) == 0.0)


def test_jam_distance_is_honoured():
  """At gap = jam + tau v behind a lead at v every residual is 0: the plan holds v; with another jam it moves."""
  fn = casadi_function("op10s")
  hold, traj, cost = fn(params(v0=20.0, x_lead=8.0 + 1.3 * 20.0, jam=8.0), np.zeros(20))
  assert float(cost) == pytest.approx(0.0, abs=1e-12) and np.allclose(np.asarray(traj)[1], 20.0, atol=1e-9)
  _, moved, _ = fn(params(v0=20.0, x_lead=8.0 + 1.3 * 20.0, jam=4.0), np.zeros(20))
  assert float(np.asarray(moved)[1, 1]) > 20.0 + 1e-3      # 4 m too far: speeds up
  planner = MpcPlanner(cp("mpc", **{"plannerParams.jamDistance": 8.0}))
  assert planner.update(car_state(20.0), lead(8.0 + 1.3 * 20.0, 20.0), 0.0).a_target == pytest.approx(0.0, abs=1e-6)


def test_a_target_is_not_clipped_to_the_cruise_table():
  plan = MpcPlanner(cp("mpc", **{"plannerParams.mpcIterations": 0})).update(car_state(5.0), lead(40.0, 20.0), 0.0)
  _, a_cruise_max = accel_limits(5.0, True, 0.0)
  assert plan.a_target > a_cruise_max   # 1.24 > 1.2: the fork hands the MPC's solution on as it is
  assert plan.a_target <= 2.0


@pytest.mark.parametrize("kind", ["compiled", "casadi"])
@pytest.mark.parametrize("grid", sorted(GRIDS))
def test_rti_converges_to_the_converged_solution_on_a_constant_problem(grid, kind):
  converged, _ = mpc_solver(grid, kind, iterations=0)
  rti, _ = mpc_solver(grid, kind, iterations=1)
  n = GRIDS[grid].n
  for p in (params(v0=22.0, a0=0.3, x_lead=28.0, v_lead=20.0, a_lead=-0.5),
            params(v0=25.0, x_lead=60.0, v_lead=30.0, a_lead=0.5)):
    target, _, cost = converged(p, np.zeros(n))
    guess = np.zeros(n)
    errors = []
    for _ in range(30):
      guess, _, c = rti(p, guess)
      errors.append(float(np.abs(guess - target).max()))
    assert errors[0] > 1e-5           # one iteration is not the solution ...
    assert errors[-1] < 1e-7          # ... but repeated on the same problem it converges to it
    assert c == pytest.approx(cost, rel=1e-9, abs=1e-12)


def test_mpc_iterations_n_is_n_real_time_iterations():
  rti, _ = mpc_solver("op10s", "casadi", iterations=1)
  cs, ld = car_state(22.0, 0.3), lead(28.0, 20.0, -0.5)
  planner = MpcPlanner(cp("mpc", **{"plannerParams.mpcIterations": 3}), "casadi")
  plan = planner.update(cs, ld, 0.0)
  p = planner.params[0].copy()   # the CarParams values (float32) the planner solved with (row 0: one planner)
  assert list(p[:5]) == pytest.approx([22.0, 0.3, 28.0, 20.0, -0.5])
  guess = np.zeros(GRIDS["op10s"].n)
  for _ in range(3):
    guess, traj, _ = rti(p, guess)
  assert plan.a_target == pytest.approx(float(traj[2, 1]), abs=1e-12)


@pytest.mark.parametrize("iterations", [0, 1])
@pytest.mark.parametrize("grid", sorted(GRIDS))
def test_compiled_solver_identical_to_casadi(grid, iterations):
  assert compiled_solver(grid, iterations) is not None, "compiled MPC solver missing: `make setup` runs scons"
  CP = cp("mpc", **{"plannerParams.mpcGrid": grid, "plannerParams.mpcIterations": iterations})
  comp, cas = MpcPlanner(CP, "compiled"), MpcPlanner(CP, "casadi")
  assert comp.solver_name == "compiled" and cas.solver_name == "casadi"
  rng = np.random.default_rng(1)
  for i in range(40):
    cs = car_state(float(rng.uniform(0, 30)), float(rng.normal()))
    ld = lead(float(rng.uniform(1, 80)), float(rng.uniform(0, 30)), float(rng.normal()))
    pa, pb = comp.update(cs, ld, i * DT), cas.update(cs, ld, i * DT)
    assert pa.a_target == pytest.approx(pb.a_target, abs=1e-9)
    assert pa.v_target == pytest.approx(pb.v_target, abs=1e-9)


@pytest.mark.parametrize("grid", sorted(GRIDS))
def test_sqp_agrees_with_ipopt_at_the_optimum(grid):
  CP = cp("mpc", **{"plannerParams.mpcGrid": grid, "plannerParams.mpcIterations": 0})
  for cs, ld in ((car_state(22.0, 0.3), lead(28.0, 20.0, -0.5)), (car_state(10.0), lead(0.5, 5.0)),
                 (car_state(5.0), lead(40.0, 20.0)), (car_state(1.0, -0.5), lead(6.0, 0.0))):
    sqp, ip = MpcPlanner(CP, "compiled"), MpcPlanner(CP, "ipopt")
    assert sqp.update(cs, ld, 0.0).a_target == pytest.approx(ip.update(cs, ld, 0.0).a_target, abs=1e-5)


@pytest.mark.parametrize("iterations", [0, 1])
@pytest.mark.parametrize("grid", sorted(GRIDS))
def test_mpc_converges_to_desired_spacing_behind_constant_lead(grid, iterations):
  CP = cp("mpc", **{"plannerParams.mpcGrid": grid, "plannerParams.mpcIterations": iterations})
  hist = closed_loop(MpcPlanner(CP), v0=20.0, gap0=45.0, v_lead=20.0, steps=6000)
  _, v, gap = hist[-1]
  assert v == pytest.approx(20.0, abs=0.05)
  assert gap == pytest.approx(4.0 + 1.3 * 20.0, rel=0.05)   # s_des at v = v_lead
  assert all(h[0].valid for h in hist)


def test_mpc_keeps_v_nonnegative_and_no_nan_at_standstill():
  planner = MpcPlanner(cp("mpc"))
  for i in range(20):
    plan = planner.update(car_state(0.0), lead(6.0, 0.0), i * DT)
    assert math.isfinite(plan.a_target) and math.isfinite(plan.v_target)
    assert plan.v_target >= 0.0
  assert planner.last_traj[1].min() >= 0.0


@pytest.mark.parametrize("iterations", [0, 1])
def test_mpc_lead_at_half_a_meter_brakes_hard_without_nan(iterations):
  planner = MpcPlanner(cp("mpc", **{"plannerParams.mpcIterations": iterations}))
  plan = planner.update(car_state(10.0), lead(0.5, 5.0), 0.0)
  assert math.isfinite(plan.a_target) and plan.a_target < -0.5
  # jerk-limited from a = 0 the converged plan brakes at ~2.8 m/s^2 within 2 s; the first real-time
  # iteration after a reset is one Gauss-Newton step from zero jerk (-1.9), the next ones get there
  for i in range(1, 4 if iterations else 1):
    planner.update(car_state(10.0), lead(0.5, 5.0), i * DT)
  assert planner.last_traj[2].min() <= -2.5


def test_mpc_lead_lost_and_regained_and_far():
  planner = MpcPlanner(cp("mpc"))
  p1 = planner.update(car_state(20.0), lead(20.0, 18.0), 0.0)
  assert p1.has_lead and p1.a_target < 0
  p2 = planner.update(car_state(20.0), lead(0.0, 0.0, status=False), DT)   # virtual lead 50 m at v+10
  assert not p2.has_lead and p2.a_target > p1.a_target
  p3 = planner.update(car_state(20.0), lead(20.0, 18.0), 2 * DT)  # a new lead: re-initialised warm start
  assert p3.has_lead and p3.a_target < 0
  far = MpcPlanner(cp("mpc")).update(car_state(20.0), lead(200.0, 20.0), 0.0)
  assert far.valid and far.a_target >= 0.0


def test_mpc_deterministic():
  a, b = MpcPlanner(cp("mpc")), MpcPlanner(cp("mpc"))
  for i in range(30):
    pa = a.update(car_state(20.0 + 0.1 * i), lead(35.0 - 0.2 * i, 19.0), i * DT)
    pb = b.update(car_state(20.0 + 0.1 * i), lead(35.0 - 0.2 * i, 19.0), i * DT)
    assert (pa.v_target, pa.a_target, pa.v_start, pa.a_start) == (pb.v_target, pb.a_target, pb.v_start, pb.a_start)


def test_unknown_solver_and_grid_errors():
  with pytest.raises(ValueError, match="unknown MPC solver"):
    MpcPlanner(cp("mpc"), "acados")
  with pytest.raises(ValueError, match="unknown MPC grid"):
    mpc_solver("huge")
