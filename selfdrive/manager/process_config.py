"""The process table: every daemon of the stack, one process each; the same in both modes."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ProcessSpec:
  name: str
  module: str
  car_args: bool = True      # takes --planner/--preset/--param
  can_args: bool = False     # takes --interface/--channel
  sim_only: bool = False


PROCESSES = [
  ProcessSpec("loggerd", "selfdrive.loggerd.loggerd", car_args=False),
  ProcessSpec("pandad", "panda_shim.pandad", can_args=True),
  ProcessSpec("card", "selfdrive.car.card"),
  ProcessSpec("radard", "selfdrive.controls.radard"),
  ProcessSpec("plannerd", "selfdrive.controls.plannerd"),
  ProcessSpec("controlsd", "selfdrive.controls.controlsd"),
  ProcessSpec("simcar", "tools.sim.simcar", car_args=False, can_args=True, sim_only=True),
]
# Killed first when anything crashes: without controlsd, pandad forwards nothing (no output).
SAFE_STATE_KILL = ("controlsd",)
