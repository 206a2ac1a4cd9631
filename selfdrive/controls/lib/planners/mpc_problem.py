"""The longitudinal MPC as a CasADi NLP (REFERENCE §1), its solvers and its C code generation.

Decision variables: the jerk on each interval (single shooting: ego x, v, a follow exactly from
the jerk, so the dynamics are not constraints). Cost: least squares of the paper's residuals
r_ttc, r_dist, r_accel (at every node after the start) and r_jerk (every interval), subject to
v >= 0 at every node. Lead prediction: a_lead(t) = a_lead0 exp(-lambda t^2 / 2), integrated
forward with the grid's steps.

    fn = mpc_function(GRIDS["paper"], "casadi")   # or "compiled", "ipopt"
    jerk, traj, cost = fn(params, jerk_guess)       # traj: 4 x (N+1) rows x, v, a, predicted x_lead

Run as a module to generate C for SCons:  python -m ...mpc_problem --grid paper --c-out X.c
"""
from __future__ import annotations

import argparse
import hashlib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca

PARAM_NAMES = ("v0", "a0", "x_lead0", "v_lead0", "a_lead0", "tau", "w_ttc", "w_dist", "w_accel", "w_jerk",
               "a_lead_tau", "brake_decel")
JERK_BOUND = 50.0   # m/s^3, loose box that keeps QP steps bounded on the first iteration
JAM_DISTANCE = 4.0  # m, delta
GENERATED_DIR = Path(__file__).with_name("generated")


@dataclass(frozen=True)
class MpcGrid:
  name: str
  dts: tuple[float, ...]            # s, one per interval
  weight_scale: tuple[float, ...]   # per node 1..N (openpilot's x3 after step 4 on its long grid)

  @property
  def n(self) -> int:
    return len(self.dts)


GRIDS = {
  "paper": MpcGrid("paper", (0.2,) * 10, (1.0,) * 10),
  "op10s": MpcGrid("op10s", (0.2,) * 5 + (0.6,) * 15, (1.0,) * 4 + (3.0,) * 16),
}


def source_hash() -> str:
  """Identifies this formulation: a compiled solver is used only if it was built from it."""
  return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def build_nlp(grid: MpcGrid) -> tuple[dict, ca.Function, ca.Function]:
  """The NLP {'x', 'p', 'f', 'g'}, a rollout Function(jerk, p) -> 4 x (N+1) trajectory (x, v, a,
  predicted lead position), and the
  Gauss-Newton Hessian of the Lagrangian (the cost is a sum of squares, as in openpilot's MPC)."""
  p = ca.SX.sym("p", len(PARAM_NAMES))
  v0, a0, x_lead, v_lead, a_lead0, tau, w_ttc, w_dist, w_accel, w_jerk, lam, brake_decel = ca.vertsplit(p)
  jerk = ca.SX.sym("jerk", grid.n)
  x, v, a, t = ca.SX(0.0), v0, a0, 0.0
  residuals = []   # weighted: cost = sum(residuals^2), so Gauss-Newton is 2 J^T J
  g, traj = [], [ca.vertcat(x, v, a, x_lead)]
  for k, dt in enumerate(grid.dts):
    j = jerk[k]
    w = grid.weight_scale[k]
    residuals.append(ca.sqrt(w * w_jerk) * j * (0.1 * v + 1.0))
    x = x + v * dt + a * dt**2 / 2.0 + j * dt**3 / 6.0
    v = v + a * dt + j * dt**2 / 2.0
    a = a + j * dt
    t += dt
    a_lead = a_lead0 * ca.exp(-lam * t**2 / 2.0)
    v_lead = ca.fmax(v_lead + a_lead * dt, 0.0)
    x_lead = x_lead + v_lead * dt
    gap = x_lead - x
    s_des = JAM_DISTANCE + v * tau - (v_lead - v) * tau + (v**2 - v_lead**2) / (2.0 * brake_decel)
    v_pos = ca.fmax(v, 0.0)  # keeps sqrt and the scalings defined on infeasible iterates
    r_ttc = ca.exp((s_des - gap) / ((ca.sqrt(v_pos + 0.5) + 0.1) / 0.3)) - 1.0
    r_dist = (s_des - gap) / (0.05 * v_pos + 0.5)
    r_accel = a * (0.1 * v_pos + 1.0)
    residuals += [ca.sqrt(w * w_ttc) * r_ttc, ca.sqrt(w * w_dist) * r_dist, ca.sqrt(w * w_accel) * r_accel]
    g.append(v)
    traj.append(ca.vertcat(x, v, a, x_lead))
  r = ca.vertcat(*residuals)
  nlp = {"x": jerk, "p": p, "f": ca.sumsqr(r), "g": ca.vertcat(*g)}
  rollout = ca.Function("rollout", [jerk, p], [ca.horzcat(*traj)])
  # Gauss-Newton Hessian of the Lagrangian (g is linear in the jerks: it adds nothing).
  jr = ca.jacobian(r, jerk)
  lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", grid.n)
  hess = ca.Function("nlp_hess_l", [jerk, p, lam_f, lam_g], [2.0 * lam_f * ca.mtimes(jr.T, jr)])
  return nlp, rollout, hess


SQP_OPTIONS = {
  "qpsol": "qrqp",
  "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
  "hessian_approximation": "exact",   # exact = the hess_lag we pass: Gauss-Newton
  "max_iter": 50,
  "print_header": False, "print_iteration": False, "print_status": False, "print_time": False,
  "error_on_fail": False,
  "expand": True,
}
IPOPT_OPTIONS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "expand": True}


def _wrap(grid: MpcGrid, solver: ca.Function, rollout: ca.Function, name: str) -> ca.Function:
  p = ca.MX.sym("p", len(PARAM_NAMES))
  guess = ca.MX.sym("jerk_guess", grid.n)
  sol = solver(x0=guess, p=p, lbg=0.0, ubg=ca.inf, lbx=-JERK_BOUND, ubx=JERK_BOUND)
  return ca.Function(name, [p, guess], [sol["x"], rollout(sol["x"], p), sol["f"]],
                     ["p", "jerk_guess"], ["jerk", "traj", "cost"])


@cache
def casadi_function(grid_name: str) -> ca.Function:
  """The in-process SQP (sqpmethod + qrqp, Gauss-Newton Hessian, expanded to SX)."""
  grid = GRIDS[grid_name]
  nlp, rollout, hess = build_nlp(grid)
  solver = ca.nlpsol(f"sqp_{grid.name}", "sqpmethod", nlp, {**SQP_OPTIONS, "hess_lag": hess})
  return _wrap(grid, solver, rollout, f"mpc_{grid.name}")


@cache
def ipopt_function(grid_name: str) -> ca.Function:
  """The same NLP with IPOPT: a baseline for benchmarks and tests, never used on the hot path."""
  grid = GRIDS[grid_name]
  nlp, rollout, _ = build_nlp(grid)
  return _wrap(grid, ca.nlpsol(f"ipopt_{grid.name}", "ipopt", nlp, IPOPT_OPTIONS), rollout, f"ipopt_{grid.name}")


def compiled_paths(grid_name: str) -> tuple[Path, Path]:
  return GENERATED_DIR / f"libmpc_{grid_name}.so", GENERATED_DIR / f"libmpc_{grid_name}.hash"


def compiled_function(grid_name: str) -> ca.Function | None:
  """The SCons-built solver, if present and built from this exact formulation; else None."""
  lib, stamp = compiled_paths(grid_name)
  if not lib.exists() or not stamp.exists() or stamp.read_text().strip() != source_hash():
    return None
  return ca.external(f"mpc_{grid_name}", str(lib))


def generate_c(grid_name: str, c_out: Path) -> None:
  c_out = Path(c_out)
  c_out.parent.mkdir(parents=True, exist_ok=True)
  fn = casadi_function(grid_name)
  cg = ca.CodeGenerator(c_out.name, {"with_header": False})
  cg.add(fn)
  cg.generate(str(c_out.parent) + "/")
  compiled_paths(grid_name)[1].write_text(source_hash() + "\n")


def main(argv: list[str] | None = None) -> int:
  ap = argparse.ArgumentParser(description="generate C code for the MPC solver (used by SConstruct)")
  ap.add_argument("--grid", choices=sorted(GRIDS), required=True)
  ap.add_argument("--c-out", type=Path, required=True)
  a = ap.parse_args(argv)
  generate_c(a.grid, a.c_out)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
