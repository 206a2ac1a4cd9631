"""Our full stack behind a real leader: the engines the calibration fits, and the drive.

Both engines provide simulate(theta (B, P), trace) -> (spacing (B, N) m, speed (B, N) m/s): for each parameter
set, one follower of our stack behind a lead that drives the recorded leader's path: a RecordedLead scenario
whose speed is d x_lead / dt of the trace (the leader's Doppler speed with the slow correction that ties it to
the GNSS spacing, tools/realdata/models.py), so the simulated gap and the measured spacing share one leader
path. The follower starts at the measured spacing and speed, and engages at lockstep's ENGAGE_AT_S (1 s;
holding its speed until then). Free parameters: S (computeGbScale) and a scale on both feedback gain tables
(k_p, k_i); the planner's spacing policy comes from the settings given (Civic defaults, or the linear law
fitted to the car: time headway, jam distance, constant k). Samples at trace.t (10 Hz) of the 100 Hz run.

BatchStackEngine (the default): tools/sim/batch, the B parameter sets as B members of one batch (one
follower each, per-row CarParams), so the calibration screens candidates and takes its finite-difference
Jacobian in one run each (batched = True: the multi-start path). The batch engine equals the lockstep one
(tests/sim/test_batch.py); tests/realdata/test_stack.py holds this engine equal to LockstepStackEngine row
by row. The stack's CAN quantisation (wheel speeds in 0.01 km/h, accel commands in DBC steps) makes its
output piecewise constant in the parameters at tiny steps: quantized = True asks the calibration for its
coarse finite-difference step.

LockstepStackEngine: tools/sim/lockstep.py (every daemon's step class, the Civic's CAN through the DBC, the
simulated Civic), one parameter set at a time (about 15x real time per follower on one core; batched =
False: the calibration runs a coarse grid and a short refinement instead). Kept as the reference, and
selectable (`--stack-engine lockstep`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from selfdrive.car.honda.interface import CarInterface
from selfdrive.common.realtime import DT_CTRL
from tools.realdata.models import LeaderTrace, Param

STACK_PLANNERS = ("linear", "mpc")
CRUISE_MARGIN_MPS = 5.0   # set speed above the leader's fastest, so the cruise speed never caps the follower


def headway_overrides(planner: str, linear_fit: dict | None) -> dict:
  """CarParams overrides giving our planner the car's fitted spacing policy (linear law: tau, delta, k)."""
  if not linear_fit:
    return {}
  out = {"plannerParams.jamDistance": float(linear_fit["delta_m"])}
  if planner == "linear":
    k = float(linear_fit["k"])
    out.update({"plannerParams.linearTimeHeadway": float(linear_fit["tau_s"]),
                "plannerParams.linearKBP": [0.0, 40.0], "plannerParams.linearKV": [k, k]})
  else:
    out["plannerParams.mpcTimeHeadway"] = float(linear_fit["tau_s"])
  return out


@dataclass
class _StackEngine:
  """What both engines share: the free parameters and the CarParams they set."""
  planner: str = "linear"
  preset: str = "default"
  base_overrides: dict = field(default_factory=dict)
  mpc_solver: str = "auto"
  name: str = "stack"
  quantized: bool = True
  params: tuple[Param, ...] = (
    Param("gb_scale", 1.5, 8.0, 3.0, log=True),     # S: gb = control / S
    Param("gain_scale", 0.25, 4.0, 1.0, log=True),  # x k_p and k_i tables
  )

  def __post_init__(self):
    if self.planner not in STACK_PLANNERS:
      raise ValueError(f"stack planner {self.planner!r}: choose one of {', '.join(STACK_PLANNERS)}")
    CP = CarInterface.get_params(preset=self.preset, planner=self.planner, overrides=self.base_overrides)
    lt = CP.longitudinalTuning
    self._kp, self._ki, self._gb = list(lt.kpV), list(lt.kiV), float(CP.computeGbScale)

  @property
  def default_theta(self) -> np.ndarray:
    """The preset's own S and gain scale 1 (our stack as configured)."""
    return np.array([self._gb, 1.0])

  def overrides(self, theta: np.ndarray, trace: LeaderTrace) -> dict:
    gb, g = float(theta[0]), float(theta[1])
    return {**self.base_overrides, "computeGbScale": gb,
            "longitudinalTuning.kpV": [g * v for v in self._kp], "longitudinalTuning.kiV": [g * v for v in self._ki],
            "plannerParams.cruiseSpeed": float(np.max(trace.v_lead) + CRUISE_MARGIN_MPS)}

  def vehicle_config(self, theta: np.ndarray, trace: LeaderTrace):
    from tools.sim.lockstep import VehicleConfig  # the whole stack: loaded only when it runs
    return VehicleConfig(self.planner, self.preset, self.overrides(theta, trace))


def recorded_lead(trace: LeaderTrace):
  """The lead of a stack run: the trace's leader path (x_lead, hence its speed) as a RecordedLead scenario."""
  from tools.sim.scenarios import RecordedLead
  return RecordedLead(trace.t, np.maximum(np.gradient(trace.x_lead, trace.dt), 0.0), "recorded leader")


def sample_index(trace: LeaderTrace) -> np.ndarray:
  """The 100 Hz tick of each of trace.t."""
  return np.minimum(np.round(trace.t / DT_CTRL).astype(int), int(round(trace.duration_s / DT_CTRL)) - 1)


@dataclass
class LockstepStackEngine(_StackEngine):
  batched: bool = False

  def run(self, theta: np.ndarray, trace: LeaderTrace) -> dict[str, np.ndarray]:
    """One lockstep follower behind the trace's leader; its full trace (100 Hz) plus "t"."""
    from tools.sim.lockstep import Platoon
    platoon = Platoon(recorded_lead(trace), [self.vehicle_config(theta, trace)], trace.duration_s,
                      mpc_solver=self.mpc_solver)
    car = platoon.stacks[0].car.state
    car.x = platoon.lead.x - platoon.lead.length - float(trace.x_lead[0])
    car.v = float(trace.speed[0])
    res = platoon.run()
    return {"t": res.t, **res.followers[0]}

  def simulate(self, theta: np.ndarray, trace: LeaderTrace) -> tuple[np.ndarray, np.ndarray]:
    theta = np.atleast_2d(np.asarray(theta, float))
    s_out, v_out = np.empty((theta.shape[0], len(trace.t))), np.empty((theta.shape[0], len(trace.t)))
    idx = sample_index(trace)
    for b, th in enumerate(theta):
      f = self.run(th, trace)
      s_out[b], v_out[b] = f["gap"][idx], f["v"][idx]
    return s_out, v_out


@dataclass
class BatchStackEngine(_StackEngine):
  """The B parameter sets as B members of one tools/sim/batch run (see the module docstring). workers: processes
  (1: this one; the rows are split evenly over them, worth it for the MPC's row-by-row solves)."""
  batched: bool = True
  workers: int = 1

  def simulate(self, theta: np.ndarray, trace: LeaderTrace) -> tuple[np.ndarray, np.ndarray]:
    from tools.sim.batch import PlatoonMember, simulate
    theta = np.atleast_2d(np.asarray(theta, float))
    lead = recorded_lead(trace)   # one object: the batch computes one lead profile for all members
    gap0, v0 = float(trace.x_lead[0]), float(trace.speed[0])
    members = [PlatoonMember(lead, [self.vehicle_config(th, trace)], initial_gaps_m=[gap0], initial_speeds_mps=[v0])
               for th in theta]
    workers = max(1, min(self.workers, len(members)))
    res = simulate(members, trace.duration_s, traces=True, workers=workers,
                   chunk_vehicles=-(-len(members) // workers), mpc_solver=self.mpc_solver)
    idx = sample_index(trace)
    s_out = np.stack([r.followers[0]["gap"][idx] for r in res.traces])
    v_out = np.stack([r.followers[0]["v"][idx] for r in res.traces])
    return s_out, v_out


STACK_ENGINES = {"batch": BatchStackEngine, "lockstep": LockstepStackEngine}


def window_trace(trace: LeaderTrace, center_s: float, width_s: float) -> LeaderTrace:
  """The part of a trace within width_s around center_s (file time), clipped to the trace."""
  n = len(trace.t)
  w = int(round(width_s / trace.dt))
  if w >= n:
    return trace
  c = int(round((center_s - trace.t0_abs) / trace.dt))
  a = int(np.clip(c - w // 2, 0, n - w))
  sl = slice(a, a + w)
  x_f = float(np.sum(0.5 * (trace.speed[1:a + 1] + trace.speed[:a]) * trace.dt))  # follower's measured path at a
  return LeaderTrace(trace.t[:w], trace.dt, trace.v_lead[sl], trace.x_lead[sl] - x_f, trace.spacing[sl],
                     trace.speed[sl], trace.t0_abs + a * trace.dt)

