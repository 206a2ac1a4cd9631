"""Lead tracks from the longpilot_radar messages (bus 0) -> radar points.

With the Bosch radar silenced the Civic has no radar tracks on CAN. longpilot's own DBC
(opendbc/dbc/longpilot_radar.dbc) defines up to 16 LEAD_TRACK_n frames (0x500-0x50F) and a
RADAR_STATUS frame (0x510) that closes each 50 ms scan; an external radar or a bridge sends them
on a real car, the simulated car sends them in simulation. Frames with impossible values
(NaN-coded, negative or out-of-range distance, absurd speed) are dropped and counted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from opendbc.can.parser import CANParser
from selfdrive.car.honda.values import CanBus

NUM_TRACK_MSGS = 16
TRACK_ADDR0 = 0x500
STATUS_ADDR = 0x510
NAN_CODED_DIST = -327.68   # raw -32768
MAX_RANGE_M = 250.0
MAX_LATERAL_M = 20.0
MAX_REL_SPEED = 60.0        # m/s


@dataclass
class RadarPoint:
  track_id: int
  d_rel: float   # m
  y_rel: float   # m, left positive
  v_rel: float   # m/s
  a_rel: float   # m/s^2
  new_track: bool


@dataclass
class RadarData:
  points: list[RadarPoint]
  errors: list[str]
  scan_index: int


class RadarInterface:
  def __init__(self, CP):
    # Tracks come and go with targets: only RADAR_STATUS, which closes every scan, must be on time.
    msgs = [(f"LEAD_TRACK_{i}", 0) for i in range(NUM_TRACK_MSGS)] + [("RADAR_STATUS", 20)]
    self.cp = CANParser(str(CP.radarDbcName), msgs, CanBus.radar)
    self.updated_tracks: set[int] = set()
    self.dropped = 0

  def update(self, can_packets) -> RadarData | None:
    """Feed CAN packets; returns a RadarData when a RADAR_STATUS closes a scan, else None."""
    updated = self.cp.update(can_packets)
    self.updated_tracks |= {a for a in updated if TRACK_ADDR0 <= a < TRACK_ADDR0 + NUM_TRACK_MSGS}
    if STATUS_ADDR not in updated:
      return None
    status = self.cp.vl["RADAR_STATUS"]
    n = int(status["NUM_TRACKS"])
    points = []
    for i in range(min(n, NUM_TRACK_MSGS)):
      addr = TRACK_ADDR0 + i
      if addr not in self.updated_tracks:
        continue
      t = self.cp.vl[addr]
      if not t["VALID"]:
        continue
      if not self._plausible(t):
        self.dropped += 1
        continue
      points.append(RadarPoint(int(t["TRACK_ID"]), t["LONG_DIST"], t["LAT_DIST"], t["REL_SPEED"], t["REL_ACCEL"],
                               bool(t["NEW_TRACK"])))
    self.updated_tracks.clear()
    errors = []
    if not self.cp.can_valid:
      errors.append("canError")
    if status["RADAR_FAULT"]:
      errors.append("fault")
    return RadarData(points, errors, int(status["SCAN_INDEX"]))

  @staticmethod
  def _plausible(t: dict) -> bool:
    d, y, v = t["LONG_DIST"], t["LAT_DIST"], t["REL_SPEED"]
    if not all(math.isfinite(x) for x in (d, y, v)) or d <= NAN_CODED_DIST:
      return False
    return 0.0 <= d <= MAX_RANGE_M and abs(y) <= MAX_LATERAL_M and abs(v) <= MAX_REL_SPEED
