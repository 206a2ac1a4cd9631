"""The road: a scenario lead and a column of simulated Civics, each following the vehicle ahead. One
10 ms step of the car-and-lead world, shared by the lockstep platoon (tools/sim/lockstep.py) and the
real-time simulated car process (tools/sim/simcar.py):

    road = Road(scenario); car = road.add_car(gap_m, actuator=..., radar=..., presses=[...], seed=...)
    each tick t:  aheads = road.aheads()          # the vehicle ahead of each car, as at the tick's start
                  ... car.frames(t, ahead) / car.receive(t, frames) through the stack ...
                  road.advance(t)                 # the lead follows its scenario, every car integrates
                  road.sim_state(i, t)            # simState (ground truth) of car i
Radar measurements use the states at the start of the tick, so the order of the cars does not matter.
"""
from __future__ import annotations

from dataclasses import replace

from selfdrive.common.realtime import DT_CTRL
from selfdrive.messaging import new_event
from tools.sim.simulated_civic import SimulatedCivic, VehicleState


class Road:
  def __init__(self, scenario):
    self.scenario = scenario
    self.v0 = scenario.speed(0.0)
    self.lead = VehicleState(x=0.0, v=self.v0)
    self.cars: list[SimulatedCivic] = []

  def add_car(self, gap_m: float, **civic) -> SimulatedCivic:
    """A car `gap_m` behind the last vehicle, at the scenario's initial speed."""
    ahead = self.cars[-1].state if self.cars else self.lead
    car = SimulatedCivic(VehicleState(x=ahead.x - ahead.length - gap_m, v=self.v0), **civic)
    self.cars.append(car)
    return car

  def aheads(self) -> list[VehicleState]:
    """Copies of the vehicle ahead of each car."""
    return [replace(self.lead)] + [replace(c.state) for c in self.cars[:-1]]

  def advance(self, t: float) -> None:
    """The lead takes its scenario's next speed (never below 0), then every car integrates its step."""
    v_next = max(self.scenario.speed(t + DT_CTRL), 0.0)
    self.lead.a = (v_next - self.lead.v) / DT_CTRL
    self.lead.v = v_next
    self.lead.x += v_next * DT_CTRL
    for car in self.cars:
      car.advance(t)

  def ahead_of(self, i: int) -> VehicleState:
    return self.lead if i == 0 else self.cars[i - 1].state

  def sim_state(self, i: int, t: float, vehicle_index: int | None = None):
    """The simState Event (ground truth) of car i (0 = the first follower)."""
    msg, s = new_event("simState")
    car, ahead = self.cars[i], self.ahead_of(i)
    s.vehicleIndex = i + 1 if vehicle_index is None else vehicle_index
    s.x, s.v, s.a = car.state.x, car.state.v, car.state.a
    s.leadX, s.leadV = ahead.x - ahead.length, ahead.v
    s.accelCommand, s.engaged, s.ignoredFrames = car.accel_command, car.engaged, car.ignored_frames
    s.t = t
    return msg
