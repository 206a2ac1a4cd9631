"""The lead-track frames (longpilot_radar.dbc) a radar or bridge sends, from ground truth."""
from __future__ import annotations

from dataclasses import dataclass

from opendbc.can.packer import CANPacker
from selfdrive.car.honda.radar_interface import MAX_RANGE_M, NUM_TRACK_MSGS
from selfdrive.car.honda.values import RADAR_DBC, CanBus


@dataclass
class Target:
  track_id: int
  d_rel: float     # m
  y_rel: float     # m
  v_rel: float     # m/s
  a_rel: float = 0.0
  new_track: bool = False


class RadarFrameEmitter:
  def __init__(self, bus: int = CanBus.radar):
    self.packer = CANPacker(RADAR_DBC)
    self.bus = bus
    self.scan = 0

  def frames(self, targets: list[Target]) -> list[tuple[int, bytes, int]]:
    """One scan: a LEAD_TRACK_n per visible target (nearest first), then RADAR_STATUS."""
    visible = sorted((t for t in targets if 0.0 <= t.d_rel <= MAX_RANGE_M), key=lambda t: t.d_rel)[:NUM_TRACK_MSGS]
    out = []
    for i, t in enumerate(visible):
      out.append(self.packer.make_can_msg(f"LEAD_TRACK_{i}", self.bus, {
        "LONG_DIST": t.d_rel, "LAT_DIST": max(min(t.y_rel, 20.47), -20.48),
        "REL_SPEED": max(min(t.v_rel, 102.35), -102.4), "REL_ACCEL": max(min(t.a_rel, 6.35), -6.4),
        "TRACK_ID": t.track_id % 64, "VALID": 1, "NEW_TRACK": int(t.new_track)}))
    out.append(self.packer.make_can_msg("RADAR_STATUS", self.bus, {"NUM_TRACKS": len(visible),
                                                                   "SCAN_INDEX": self.scan % 65536}))
    self.scan += 1
    return out
