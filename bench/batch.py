"""Batch engine speed against SUMO and the lockstep engine, in one run.

(a) 1,000 platoons x 10 followers x 600 s of linear + PI behind the paper's oscillation, every core (the compiled
    kernel, loaded before the timing);
(b) SUMO 1.28 (libsumo, in process) with its ACC car-following model: the lead drives the same speed profile,
    10 ACC followers, 600 s at 0.01 s steps (needs the `bench` extra: `pip install .[bench]`, `make bench`);
(c) 100 platoons x 5 followers of MPC + PIF over the oscillation (100 s);
(d) the lockstep engine on one platoon of 10 (60 s: its rate per step does not depend on the duration);
plus the MPC solves of (c) both ways: a loop over the compiled solver (ctypes) vs CasADi's map over the batch.
Vehicle-steps count the vehicles a model drives; SUMO's count includes its lead (11 vehicles), which favours it.
Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])  # not bench/: bench/can.py would shadow python-can

import numpy as np  # noqa: E402

from selfdrive.common.realtime import DT_CTRL  # noqa: E402
from tools.sim.batch import PlatoonMember, simulate  # noqa: E402
from tools.sim.batch.run import lead_profile  # noqa: E402
from tools.sim.lockstep import Platoon, VehicleConfig  # noqa: E402
from tools.sim.scenarios import Oscillation  # noqa: E402

PLATOONS, FOLLOWERS, DURATION_S = 1000, 10, 600.0
MPC_PLATOONS, MPC_FOLLOWERS, MPC_DURATION_S = 100, 5, 100.0
LOCKSTEP_DURATION_S = 60.0
ROAD_M = 25_000.0


def peak_rss_mb() -> float:
  """This process and its finished workers (ru_maxrss is in kB on Linux)."""
  usage = (resource.getrusage(who).ru_maxrss for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
  return max(usage) / 1024


def batch_linear() -> float:
  osc = Oscillation()
  members = [PlatoonMember(osc, [VehicleConfig()] * FOLLOWERS) for _ in range(PLATOONS)]
  simulate(members[:1], 1.0)   # loads the compiled kernel (compiles it, once per machine: see the README)
  t0 = time.perf_counter()
  res = simulate(members, DURATION_S)
  assert res.kernels == ["numba"] * len(res.kernels), res.kernels
  return res.vehicle_steps / (time.perf_counter() - t0)


def batch_mpc() -> float:
  osc = Oscillation()
  members = [PlatoonMember(osc, [VehicleConfig("mpc")] * MPC_FOLLOWERS) for _ in range(MPC_PLATOONS)]
  t0 = time.perf_counter()
  res = simulate(members, MPC_DURATION_S)
  return res.vehicle_steps / (time.perf_counter() - t0)


def lockstep() -> float:
  platoon = Platoon(Oscillation(), [VehicleConfig() for _ in range(FOLLOWERS)], LOCKSTEP_DURATION_S)
  t0 = time.perf_counter()
  platoon.run()
  return FOLLOWERS * LOCKSTEP_DURATION_S / DT_CTRL / (time.perf_counter() - t0)


def mpc_map_vs_loop(n: int = 500) -> dict:
  """ms per RTI solve for n rows: a loop over the compiled solver vs CasADi's map (serial) of the same SQP."""
  from selfdrive.controls.lib.planners.mpc_problem import GRIDS, casadi_function, compiled_solver
  CP = VehicleConfig("mpc").car_params()
  pp = CP.plannerParams
  rng = np.random.default_rng(0)
  params = np.array([[v, 0.0, 4.0 + 1.3 * v + d, v + dv, 0.0, pp.mpcTimeHeadway, pp.jamDistance, pp.wTtc, pp.wDist,
                      pp.wAccel, pp.wJerk, pp.aLeadTau, pp.mpcBrakeDecel]
                     for v, d, dv in zip(rng.uniform(5, 30, n), rng.uniform(-5, 5, n), rng.uniform(-2, 2, n))])
  guess = np.zeros((n, GRIDS[str(pp.mpcGrid)].n))
  solver = compiled_solver(str(pp.mpcGrid), 1)
  t0 = time.perf_counter()
  for r in range(n):
    solver(params[r], guess[r])
  loop = (time.perf_counter() - t0) / n * 1e3
  mapped = casadi_function(str(pp.mpcGrid), 1).map(n)
  mapped(params.T, guess.T)   # the first call builds it
  t0 = time.perf_counter()
  mapped(params.T, guess.T)
  return {"mpc_loop_compiled_ms_per_solve": round(loop, 4),
          "mpc_casadi_map_ms_per_solve": round((time.perf_counter() - t0) / n * 1e3, 4)}


def sumo() -> float | None:
  """SUMO's ACC model on the same platoon; None when the bench extra is not installed."""
  try:
    import libsumo
    import sumo
  except ImportError:
    return None
  home = Path(sumo.SUMO_HOME)
  netconvert = shutil.which("netconvert", path=str(home / "bin")) or str(home / "bin" / "netconvert")
  n_ticks = int(round(DURATION_S / DT_CTRL))
  _, v_lead, _ = lead_profile(Oscillation(), n_ticks + 1)
  gap0 = VehicleConfig().equilibrium_gap(float(v_lead[0]))
  with tempfile.TemporaryDirectory() as d:
    d = Path(d)
    (d / "n.nod.xml").write_text(f'<nodes><node id="a" x="0" y="0"/><node id="b" x="{ROAD_M}" y="0"/></nodes>')
    (d / "e.edg.xml").write_text('<edges><edge id="r" from="a" to="b" numLanes="1" speed="60"/></edges>')
    subprocess.run([netconvert, "-n", str(d / "n.nod.xml"), "-e", str(d / "e.edg.xml"), "-o", str(d / "net.xml")],
                   check=True, capture_output=True)
    vehicles = []
    for i in range(FOLLOWERS + 1):
      pos = 5000.0 - i * (gap0 + 4.5)
      vehicles.append(f'<vehicle id="v{i}" type="{"lead" if i == 0 else "acc"}" route="r" depart="0" '
                      f'departPos="{pos:.2f}" departSpeed="{v_lead[0]}"/>')
    (d / "r.rou.xml").write_text(
      '<routes><vType id="acc" carFollowModel="ACC" length="4.5" minGap="4.0" accel="2.0" decel="3.5" tau="1.7"/>'
      '<vType id="lead" length="4.5" accel="5" decel="9"/><route id="r" edges="r"/>' + "".join(vehicles) + "</routes>")
    libsumo.start(["sumo", "-n", str(d / "net.xml"), "-r", str(d / "r.rou.xml"), "--step-length", str(DT_CTRL),
                   "--no-step-log", "--no-warnings", "--collision.action", "none"])
    try:
      libsumo.simulationStep()
      libsumo.vehicle.setSpeedMode("v0", 0)
      t0 = time.perf_counter()
      for k in range(n_ticks):
        libsumo.vehicle.setSpeed("v0", float(v_lead[k + 1]))
        libsumo.simulationStep()
      wall = time.perf_counter() - t0
      assert libsumo.vehicle.getIDCount() == FOLLOWERS + 1, "every SUMO vehicle stays on the road"
    finally:
      libsumo.close()
  return (FOLLOWERS + 1) * n_ticks / wall


def main() -> None:
  out: dict = {}
  out["batch_veh_steps_per_s"] = round(batch_linear())
  s = sumo()
  out["sumo_veh_steps_per_s"] = round(s) if s else None
  out["batch_vs_sumo_x"] = round(out["batch_veh_steps_per_s"] / s, 2) if s else None
  out["batch_mpc_veh_steps_per_s"] = round(batch_mpc())
  out.update(mpc_map_vs_loop())
  out["lockstep_veh_steps_per_s"] = round(lockstep())
  out["batch_vs_lockstep_x"] = round(out["batch_veh_steps_per_s"] / out["lockstep_veh_steps_per_s"], 1)
  out["batch_peak_rss_mb"] = round(peak_rss_mb(), 1)
  print(json.dumps(out))


if __name__ == "__main__":
  main()
