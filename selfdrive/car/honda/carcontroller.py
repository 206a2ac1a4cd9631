"""Honda Civic Bosch CarController: CarControl -> CAN frames, from a 100 Hz loop.

ACC_CONTROL and ACC_CONTROL_ON at 50 Hz, ACC_HUD and RADAR_HUD at 10 Hz, and a UDS
tester-present to the Bosch radar every 10 frames to keep it silenced (the start-up silencing
itself is CarInterface.init's job, under the diagnostics safety mode).
"""
from __future__ import annotations

from opendbc.can.packer import CANPacker
from selfdrive.car.honda import hondacan
from selfdrive.controls.lib.longcontrol import LongCtrlState

ACC_PERIOD = 2        # frames at 100 Hz -> 50 Hz
HUD_PERIOD = 10       # -> 10 Hz
TESTER_PRESENT_PERIOD = 10


class CarController:
  def __init__(self, CP):
    self.CP = CP
    self.packer = CANPacker(str(CP.dbcName))
    self.frame = 0

  def update(self, CC, CS) -> list[tuple[int, bytes, int]]:
    """One 100 Hz frame. CC: carControl reader; CS: the latest carState reader."""
    frames: list[tuple[int, bytes, int]] = []
    active = bool(CC.longActive)
    gb = float(CC.actuators.gb) if active else 0.0
    state = CC.actuators.longControlState.raw
    if self.frame % TESTER_PRESENT_PERIOD == 0 and self.CP.openpilotLongitudinalControl:
      frames.append(hondacan.tester_present_frame())
    if self.frame % ACC_PERIOD == 0:
      standstill = state == LongCtrlState.stopping and bool(CS.standstill)
      release = state == LongCtrlState.starting
      frames += hondacan.create_acc_commands(self.packer, active, gb, standstill, release)
    if self.frame % HUD_PERIOD == 0:
      hud = CC.hudControl
      frames += hondacan.create_acc_hud(self.packer, bool(CC.enabled), float(hud.setSpeed), bool(hud.leadVisible),
                                        int(hud.leadDistanceBars), float(CS.vEgo))
    self.frame += 1
    return frames
