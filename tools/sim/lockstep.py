"""Lockstep simulation: the real step classes of every follower, one process, true clocks.

Each follower is a full stack on its own in-memory bus: MemoryPanda (the safety model) + every step
class of the process registry (selfdrive/manager/process_config.py), and its SimulatedCivic on the
shared road (tools/sim/road.py, the same car-and-lead step as the real-time simcar). Every 10 ms tick,
in the registry's TICK_ORDER: car frames -> pandad -> card (carState) -> radard -> plannerd ->
controlsd -> card (sendcan), then the frames pandad let through reach the car, then the road advances.
Radar measurements use the states at the start of the tick, so the order of vehicles does not matter.
Deterministic: the same configuration and seed give byte-identical rlogs.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from panda_shim.panda import MemoryPanda
from selfdrive.car.honda.interface import CarInterface
from selfdrive.common.daemon import StepRunner
from selfdrive.common.realtime import DT_CTRL
from selfdrive.loggerd.logwriter import RouteWriter
from selfdrive.manager.process_config import TICK_ORDER, process
from selfdrive.messaging import InMemoryContext, PubMaster
from selfdrive.messaging.services import SERVICES
from tools.sim import switches as sim_switches
from tools.sim.road import Road
from tools.sim.simulated_civic import ActuatorModel, ButtonPress, RadarModel, VehicleState

ENGAGE_AT_S = 1.0


@dataclass
class VehicleConfig:
  """One follower: its stack's configuration and its simulated car."""
  planner: str = "linear"
  preset: str = "default"
  overrides: dict = field(default_factory=dict)   # CarParams fields by dotted path
  actuator: ActuatorModel = field(default_factory=ActuatorModel)
  radar: RadarModel = field(default_factory=RadarModel)
  switches: tuple[str, ...] = ()   # tools/sim/switches.py: elements taken out of a side run

  def car_params(self):
    return CarInterface.get_params(preset=self.preset, planner=self.planner, overrides=self.overrides)

  def equilibrium_gap(self, v: float) -> float:
    """The spacing (m) this planner holds at constant speed v behind a lead at v."""
    pp = self.car_params().plannerParams
    if self.planner == "linear":
      return pp.jamDistance + pp.linearTimeHeadway * v
    if self.planner == "mpc":
      return pp.jamDistance + pp.mpcTimeHeadway * v
    v0 = max(pp.cruiseSpeed, v + 0.1)
    return float((pp.idmS0 + v * pp.idmT) / np.sqrt(1.0 - (v / v0) ** pp.idmDelta))


TRACE_FIELDS = ("x", "v", "a", "gap", "v_lead", "v_target", "a_target", "v_start", "a_start", "v_pid", "a_pid",
                "p", "i", "f", "control", "gb", "state", "enabled", "accel_command", "plan_t", "a_min", "a_max")
# trace field <- longitudinalPlan / controlsState field, read once per message (not once per tick)
PLAN_TRACE = (("v_target", "vTarget"), ("a_target", "aTarget"), ("v_start", "vStart"), ("a_start", "aStart"),
              ("a_min", "aTargetMin"), ("a_max", "aTargetMax"))
CONTROLS_TRACE = (("v_pid", "vPid"), ("a_pid", "aPid"), ("p", "upAccelCmd"), ("i", "uiAccelCmd"),
                  ("f", "ufAccelCmd"), ("control", "control"), ("gb", "gb"))


class VehicleStack:
  """`car`: anything with frames(t, lead) -> frames and receive(t, frames): a SimulatedCivic, or a
  recording played back (tools/replay/redrive.py)."""

  def __init__(self, index: int, cfg: VehicleConfig, car, log_root: Path | None, mpc_solver: str = "auto",
               CP=None, route: str | None = None):
    self.index, self.cfg, self.car = index, cfg, car
    self.ctx = InMemoryContext()
    CP = CP if CP is not None else cfg.car_params()
    self.panda = MemoryPanda(clock=lambda: self.ctx.now_ns() / 1e9)
    self.tap = self.ctx.tap()
    extra = {"pandad": ((self.panda,), {}), "plannerd": ((CP,), {"mpc_solver": mpc_solver})}
    self.runners = {}
    for name in dict.fromkeys(TICK_ORDER):
      args, kwargs = extra.get(name, ((CP,), {}))
      step = process(name).make_step(*args, **kwargs)
      if name == "plannerd":
        step = sim_switches.plannerd(step, cfg.switches)
      self.runners[name] = StepRunner(step, self.ctx, name)
    self.sim_pm = PubMaster(["simState"], context=self.ctx)
    self.writer = RouteWriter(log_root, route or f"vehicle{index}") if log_root is not None else None
    self.trace: dict[str, list] = {k: [] for k in TRACE_FIELDS}
    # the latest plan's and controlsState's trace values (NaN / off before the first), and their lists
    self._plan_values: tuple = (np.nan,) * len(PLAN_TRACE) + (np.nan,)   # ... + plan_t: when it was made (s)
    self._ctl_values: tuple = (np.nan,) * len(CONTROLS_TRACE) + (0, False)   # ... + state, enabled
    self._plan_lists = [self.trace[k] for k, _ in PLAN_TRACE] + [self.trace["plan_t"]]
    self._ctl_lists = [self.trace[k] for k, _ in CONTROLS_TRACE] + [self.trace["state"], self.trace["enabled"]]

  def tick(self, t: float, lead: VehicleState | None, truth: Callable[[], object] | None = None) -> None:
    """One 10 ms step. `lead` is the ground truth ahead (None when the car is a recording); `truth`
    makes the simState to publish once the car has heard the stack (the road's)."""
    self.ctx.set_time(t)
    self.panda.deliver(self.car.frames(t, lead))
    for name in TICK_ORDER:
      self.runners[name].run_once(t)
    self.car.receive(t, self.panda.take_tx())
    if truth is not None:
      self.sim_pm.send("simState", truth())
    self._record(lead)

  def _record(self, lead: VehicleState | None) -> None:
    while self.tap:
      service, m = self.tap.popleft()
      if self.writer is not None and SERVICES[service].logged:
        self.writer.write(m.data, self.ctx.t_ns)
      if service == "longitudinalPlan":
        plan = m.view(service)
        self._plan_values = tuple(getattr(plan, name) for _, name in PLAN_TRACE) + (m.log_mono_time / 1e9,)
      elif service == "controlsState":
        ctl = m.view(service)
        self._ctl_values = tuple(getattr(ctl, name) for _, name in CONTROLS_TRACE) + \
            (ctl.longControlState.raw, bool(ctl.enabled))
    if lead is None:
      return
    tr, car = self.trace, self.car.state
    tr["x"].append(car.x)
    tr["v"].append(car.v)
    tr["a"].append(car.a)
    tr["gap"].append(lead.x - lead.length - car.x)
    tr["v_lead"].append(lead.v)
    tr["accel_command"].append(self.car.accel_command)
    for lst, value in zip(self._plan_lists, self._plan_values):
      lst.append(value)
    for lst, value in zip(self._ctl_lists, self._ctl_values):
      lst.append(value)

  def close(self) -> None:
    if self.writer is not None:
      self.writer.close()


@dataclass
class PlatoonResult:
  t: np.ndarray
  lead_x: np.ndarray
  lead_v: np.ndarray
  lead_a: np.ndarray
  followers: list[dict[str, np.ndarray]]
  configs: list[VehicleConfig]
  log_dirs: list[Path]
  disturbance_start: float
  disturbance_end: float

  @property
  def collision(self) -> bool:
    return any(bool(np.any(f["gap"] <= 0.0)) for f in self.followers)


class Platoon:
  """A scenario lead plus followers; follower i's virtual radar sees vehicle i-1."""

  def __init__(self, scenario, configs: list[VehicleConfig], duration_s: float, seed: int = 0,
               log_root: Path | None = None, mpc_solver: str = "auto", engage_at_s: float = ENGAGE_AT_S):
    self.scenario, self.configs, self.duration_s = scenario, configs, duration_s
    self.road = Road(scenario)
    self.lead = self.road.lead
    self.stacks: list[VehicleStack] = []
    for i, cfg in enumerate(configs, start=1):
      car = self.road.add_car(cfg.equilibrium_gap(self.road.v0), actuator=replace(cfg.actuator),
                              radar=replace(cfg.radar), presses=[ButtonPress(engage_at_s)], seed=seed * 1000 + i)
      root = (Path(log_root) / f"vehicle{i}") if log_root is not None else None
      self.stacks.append(VehicleStack(i, cfg, car, root, mpc_solver))

  def run(self, progress: Callable[[float], None] | None = None,
          stop: Callable[[Platoon, int], bool] | None = None, stop_check_ticks: int = 100) -> PlatoonResult:
    """Run for duration_s, or less: `stop(platoon, ticks_done)` is asked every stop_check_ticks ticks
    (e.g. "has every follower settled?") and ends the run when it says True."""
    n = int(round(self.duration_s / DT_CTRL))
    lead_x, lead_v, lead_a = np.zeros(n), np.zeros(n), np.zeros(n)
    try:
      for k in range(n):
        t = k * DT_CTRL
        lead_x[k], lead_v[k], lead_a[k] = self.lead.x, self.lead.v, self.lead.a
        for i, (stack, ahead) in enumerate(zip(self.stacks, self.road.aheads())):
          stack.tick(t, ahead, lambda i=i, t=t: self.road.sim_state(i, t))
        self.road.advance(t)
        if progress is not None and k % 100 == 0:
          progress((k + 1) / n)
        if stop is not None and (k + 1) % stop_check_ticks == 0 and stop(self, k + 1):
          n = k + 1
          lead_x, lead_v, lead_a = lead_x[:n], lead_v[:n], lead_a[:n]
          break
    finally:
      for s in self.stacks:
        s.close()
    if progress is not None:
      progress(1.0)
    followers = [{k: np.asarray(v) for k, v in s.trace.items()} for s in self.stacks]
    phases = getattr(self.scenario, "phases", [])
    start = phases[0].t_begin_s if phases else 0.0
    return PlatoonResult(np.arange(n) * DT_CTRL, lead_x, lead_v, lead_a, followers, self.configs,
                         [s.writer.root for s in self.stacks if s.writer is not None], float(start),
                         float(min(self.scenario.disturbance_end, n * DT_CTRL)))
