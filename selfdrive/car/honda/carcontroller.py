"""Honda Civic Bosch CarController: CarControl -> CAN frames, from a 100 Hz loop.

ACC_CONTROL and ACC_CONTROL_ON at 50 Hz, ACC_HUD and RADAR_HUD at 10 Hz, and a UDS tester-present to
the Bosch radar every 10 frames to keep it silenced (the start-up silencing itself is
CarInterface.init's job, under the diagnostics safety mode). Returns with the frames what it actually
encoded (carOutput): ACCEL_COMMAND and GAS_COMMAND read back from the ACC_CONTROL frame it built.
"""
from __future__ import annotations

from opendbc.can.packer import CANPacker
from selfdrive.car.honda import hondacan
from selfdrive.car.honda.values import GAS_INACTIVE
from selfdrive.controls.lib.longcontrol import LongCtrlState
from selfdrive.messaging import new_event

ACC_PERIOD = 2        # frames at 100 Hz -> 50 Hz
HUD_PERIOD = 10       # -> 10 Hz
TESTER_PRESENT_PERIOD = 10


class CarController:
  def __init__(self, CP):
    self.CP = CP
    self.packer = CANPacker(str(CP.dbcName))
    acc = self.packer.dbc.message("ACC_CONTROL")
    self.accel_sig, self.gas_sig, self.brake_sig = (acc.signal(s) for s in ("ACCEL_COMMAND", "GAS_COMMAND",
                                                                          "BRAKE_REQUEST"))
    self.frame = 0
    self.gb_sent, self.accel_sent, self.gas_sent, self.brake_sent = 0.0, 0.0, float(GAS_INACTIVE), False

  def update(self, CC, CS, now_nanos: int = 0):
    """One 100 Hz frame. CC: carControl reader; CS: the latest carState. -> (carOutput Event, frames)."""
    frames: list[tuple[int, bytes, int]] = []
    active = bool(CC.longActive)
    gb = float(CC.actuators.gb) if active else 0.0
    state = CC.actuators.longControlState.raw
    if self.frame % TESTER_PRESENT_PERIOD == 0 and self.CP.openpilotLongitudinalControl:
      frames.append(hondacan.tester_present_frame())
    acc_sent = self.frame % ACC_PERIOD == 0
    if acc_sent:
      standstill = state == LongCtrlState.stopping and bool(CS.standstill)
      release = state == LongCtrlState.starting
      acc = hondacan.create_acc_commands(self.packer, active, gb, standstill, release)
      dat = acc[0][1]
      self.accel_sent = self.accel_sig.raw(dat) * self.accel_sig.factor
      self.gas_sent = float(self.gas_sig.raw(dat) * self.gas_sig.factor)
      self.brake_sent = bool(self.brake_sig.raw(dat))
      self.gb_sent = gb
      frames += acc
    if self.frame % HUD_PERIOD == 0:
      hud = CC.hudControl
      frames.append(hondacan.create_acc_hud(self.packer, bool(CC.enabled), float(hud.setSpeed), bool(hud.leadVisible),
                                            int(hud.leadDistanceBars)))
      frames.append(hondacan.create_radar_hud(self.packer))
    self.frame += 1
    msg, out = new_event("carOutput")
    act = out.init("actuatorsOutput")
    act.accel, act.gb, act.longControlState = self.accel_sent, self.gb_sent, state
    out.gasCommand, out.brakeRequest, out.accSent = self.gas_sent, self.brake_sent, acc_sent
    return msg, frames
