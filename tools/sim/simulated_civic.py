"""SimulatedCivic: the car as the stack sees it over CAN (a pure step class: frames in, frames out).

  * hears the stack's ACC_CONTROL / ACC_CONTROL_ON on the powertrain bus through our CANParser
    (a frame failing checksum or counter is ignored, as the car would, and counted);
  * the Bosch powertrain answers ACCEL_COMMAND with a gain ("strength"), an optional first-order
    lag and an optional pure delay (default: the paper's model, a pure scaling, strength 1.0);
  * integrates longitudinal motion (v >= 0);
  * sends every message carstate reads at the car's real rates with valid counters/checksums,
    presses the cruise buttons its scenario asks for, and carries a virtual radar that sends the
    lead-track frames from ground truth (optional noise and dropout);
  * models the stock Bosch radar: it sends its own ACC frames until silenced over UDS, and talks
    again if tester-present stops for longer than its session timeout.
"""
from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass, field

from opendbc.can.parser import CANParser
from selfdrive.car.honda import hondacan
from selfdrive.car.honda.values import CAR, DBC, CanBus, CruiseButtons
from selfdrive.common.numeric import maximum, where
from selfdrive.common.realtime import DT_CTRL
from tools.sim.civic_can import CarInputs, CivicCanEmitter
from tools.sim.virtual_radar import RadarFrameEmitter, Target

RADAR_PERIOD = 5            # frames: 20 Hz scans
COMMAND_TIMEOUT_S = 0.1     # the powertrain drops a command older than this (coasts)
UDS_SESSION_TIMEOUT_S = 2.0  # the radar resumes without tester-present for this long
STOCK_RADAR_PERIOD = 2      # its ACC_CONTROL at 50 Hz
VEHICLE_LENGTH_M = 4.5


@dataclass
class ActuatorModel:
  strength: float = 1.0      # a = strength * ACCEL_COMMAND (1: perfect, < 1 weak, > 1 strong)
  lag_s: float = 0.0         # first-order time constant (0: none)
  delay_s: float = 0.0       # pure delay (0: none)


@dataclass
class RadarModel:
  noise_dist_m: float = 0.0      # std-dev of distance noise
  noise_speed_mps: float = 0.0   # std-dev of relative-speed noise
  dropout: float = 0.0           # probability a scan misses the lead


@dataclass
class ButtonPress:
  t: float                   # s, press start
  button: int = CruiseButtons.DECEL_SET
  hold_s: float = 0.2

  def held(self, t: float) -> bool:
    return self.t <= t < self.t + self.hold_s


@dataclass
class VehicleState:
  x: float                   # m, front bumper
  v: float                   # m/s
  a: float = 0.0             # m/s^2
  length: float = VEHICLE_LENGTH_M


def actuator_step(a_prev, a_des, lag_s):
  """The powertrain's first-order lag over one 10 ms step toward a_des (lag_s = 0: none); scalars or arrays."""
  lagged = lag_s > 0
  return where(lagged, a_prev + DT_CTRL / where(lagged, lag_s, 1.0) * (a_des - a_prev), a_des)


def motion_step(x, v, a):
  """One 10 ms step of longitudinal motion (semi-implicit Euler, v >= 0): (x, v, a) after it."""
  a = where((v <= 0.0) & (a < 0.0), 0.0, a)
  v = maximum(v + a * DT_CTRL, 0.0)
  return x + v * DT_CTRL, v, a


def delay_ticks(delay_s):
  """The pure delay as whole 10 ms steps."""
  return int(round(delay_s / DT_CTRL))


@dataclass
class SimulatedCivic:
  state: VehicleState
  actuator: ActuatorModel = field(default_factory=ActuatorModel)
  radar: RadarModel = field(default_factory=RadarModel)
  presses: list[ButtonPress] = field(default_factory=lambda: [ButtonPress(1.0)])
  seed: int = 0

  def __post_init__(self):
    dbc = DBC[CAR.HONDA_CIVIC_BOSCH_2019]
    self.emitter = CivicCanEmitter(dbc)
    self.radar_emitter = RadarFrameEmitter()
    self.stock_radar = CivicCanEmitter(dbc).packer
    self.parser = CANParser(dbc, [("ACC_CONTROL", 0), ("ACC_CONTROL_ON", 0)], CanBus.powertrain)
    self.rng = random.Random(self.seed)
    self.frame = 0
    self.accel_command = 0.0
    self.command_t = -1e9
    self.engaged = False
    self.radar_silenced = False
    self.last_tester_present = -1e9
    self.uds_session = False
    self.delay_line: deque[float] = deque([0.0] * max(delay_ticks(self.actuator.delay_s), 0))
    self.inputs = CarInputs(v=self.state.v)

  # --- what the car hears ---------------------------------------------------------------
  @property
  def ignored_frames(self) -> int:
    return self.parser.errors["checksum"] + self.parser.errors["counter"] + self.parser.errors["length"]

  def receive(self, t: float, frames) -> None:
    """Frames the stack put on the car's buses (through the panda)."""
    for addr, dat, _bus in frames:
      if addr == hondacan.RADAR_UDS_ADDR:
        self._uds(t, dat)
    updated = self.parser.update([(int(round(t * 1e9)), frames)])
    if 0x1DF in updated:
      acc = self.parser.vl["ACC_CONTROL"]
      on = self.parser.vl["ACC_CONTROL_ON"]["CONTROL_ON"]
      self.engaged = acc["CONTROL_ON"] == 5 and bool(on)
      self.accel_command = acc["ACCEL_COMMAND"] if self.engaged else 0.0
      self.command_t = t

  def _uds(self, t: float, dat: bytes) -> None:
    if dat == hondacan.UDS_EXTENDED_SESSION:
      self.uds_session = True
    elif dat == hondacan.UDS_DISABLE_COMMS and self.uds_session:
      self.radar_silenced = True
    elif dat == hondacan.UDS_TESTER_PRESENT:
      pass
    self.last_tester_present = t

  # --- physics ----------------------------------------------------------------------------
  def _commanded_accel(self, t: float) -> float:
    fresh = t - self.command_t <= COMMAND_TIMEOUT_S
    a_cmd = self.accel_command if (fresh and self.engaged) else 0.0
    a_des = self.actuator.strength * a_cmd
    if self.delay_line:
      self.delay_line.append(a_des)
      a_des = self.delay_line.popleft()
    return actuator_step(self.state.a, a_des, self.actuator.lag_s)

  def advance(self, t: float) -> None:
    """Integrate one 10 ms step (semi-implicit Euler, v >= 0)."""
    s = self.state
    s.x, s.v, s.a = motion_step(s.x, s.v, self._commanded_accel(t))
    if self.radar_silenced and t - self.last_tester_present > UDS_SESSION_TIMEOUT_S:
      self.radar_silenced = False  # the session timed out: the stock radar talks again
      self.uds_session = False

  # --- what the car says ------------------------------------------------------------------
  def _buttons(self, t: float) -> int:
    for p in self.presses:
      if p.held(t):
        return p.button
    return CruiseButtons.NONE

  def frames(self, t: float, lead: VehicleState | None) -> list[tuple[int, bytes, int]]:
    """Frames the car sends at this 10 ms step (powertrain + radar buses)."""
    self.inputs.v = self.state.v
    self.inputs.buttons = self._buttons(t)
    self.inputs.acc_status = self.engaged
    out = self.emitter.frames(self.frame, self.inputs)
    if not self.radar_silenced and self.frame % STOCK_RADAR_PERIOD == 0:
      out.append(self.stock_radar.make_can_msg("ACC_CONTROL", CanBus.powertrain,
                                               {"GAS_COMMAND": -30000, "ACCEL_COMMAND": 0.0}))
    if self.frame % RADAR_PERIOD == 0:
      out += self.radar_emitter.frames(self._targets(lead))
    self.frame += 1
    return out

  def _targets(self, lead: VehicleState | None) -> list[Target]:
    if lead is None or (self.radar.dropout > 0 and self.rng.random() < self.radar.dropout):
      return []
    gap = lead.x - lead.length - self.state.x
    v_rel = lead.v - self.state.v
    if self.radar.noise_dist_m > 0:
      gap += self.rng.gauss(0.0, self.radar.noise_dist_m)
    if self.radar.noise_speed_mps > 0:
      v_rel += self.rng.gauss(0.0, self.radar.noise_speed_mps)
    return [Target(1, gap, 0.0, v_rel, lead.a - self.state.a)]
