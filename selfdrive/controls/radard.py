"""radard (20 Hz): radar points -> tracks (a Kalman filter on each lead's speed) -> radarState.

Each radar track id keeps a constant-acceleration Kalman filter on the lead's absolute speed
(vEgo + vRel), giving vLeadK and aLeadK (kf1d_update and a_lead_tau_step are pure steps on scalars or
NumPy arrays, for a batch engine too). The radar port is found by CP.carName. leadOne is the closest
track in the ego lane (|yRel| < half a lane), leadTwo the next. aLeadTau is 1.5 s while the lead's acceleration is
small and decays while it is large (openpilot's rule: a hard-braking lead keeps braking).
"""
from __future__ import annotations

from selfdrive.car.car_helpers import get_radar_interface
from selfdrive.common.numeric import where
from selfdrive.common.realtime import DT_PLAN
from selfdrive.common.simple_kalman import kf1d_update
from selfdrive.messaging import can_capnp_to_list, new_event

LEAD_KF_GAIN = (0.1988689, 0.28555364)  # openpilot's steady-state gain at 20 Hz
LANE_HALF_WIDTH = 1.8                    # m
LEAD_ACCEL_TAU = 1.5                     # s
A_LEAD_SMALL = 0.5                       # m/s^2
TAU_DECAY = 0.9


def a_lead_tau_step(a_lead_tau, a_lead):
  """openpilot's rule, on scalars or arrays: 1.5 s while the lead's acceleration is small, decaying by
  TAU_DECAY per scan while it is large (a hard-braking lead keeps braking)."""
  return where(abs(a_lead) < A_LEAD_SMALL, LEAD_ACCEL_TAU, a_lead_tau * TAU_DECAY)


def track_step(v_lead_k, a_lead_k, cnt, a_lead_tau, v_lead, new):
  """One scan of a lead track, on scalars or arrays: a new track (`new`) starts its filter at the measured
  speed v_lead; an existing one updates it. -> (vLeadK, aLeadK, cnt, aLeadTau) after the scan."""
  v_lead_k, a_lead_k = where(new, v_lead, v_lead_k), where(new, 0.0, a_lead_k)
  cnt, a_lead_tau = where(new, 0, cnt), where(new, LEAD_ACCEL_TAU, a_lead_tau)
  v_upd, a_upd = kf1d_update(v_lead_k, a_lead_k, v_lead, DT_PLAN, LEAD_KF_GAIN)
  seen = cnt > 0   # the first scan only initialises the filter
  v_lead_k, a_lead_k = where(seen, v_upd, v_lead_k), where(seen, a_upd, a_lead_k)
  return v_lead_k, a_lead_k, cnt + 1, a_lead_tau_step(a_lead_tau, a_lead_k)


class Track:
  def __init__(self, track_id: int, v_lead: float):
    self.track_id = track_id
    self.v_lead_k, self.a_lead_k = v_lead, 0.0
    self.a_lead_tau = LEAD_ACCEL_TAU
    self.d_rel = self.y_rel = self.v_rel = self.v_lead = self.a_rel = 0.0
    self.cnt = 0

  def update(self, d_rel: float, y_rel: float, v_rel: float, a_rel: float, v_ego: float) -> None:
    self.d_rel, self.y_rel, self.v_rel, self.a_rel = d_rel, y_rel, v_rel, a_rel
    self.v_lead = v_ego + v_rel
    self.v_lead_k, self.a_lead_k, self.cnt, self.a_lead_tau = track_step(self.v_lead_k, self.a_lead_k, self.cnt,
                                                                         self.a_lead_tau, self.v_lead, False)

  def fill(self, lead) -> None:
    lead.status = True
    lead.dRel, lead.yRel, lead.vRel, lead.aRel = self.d_rel, self.y_rel, self.v_rel, self.a_rel
    lead.vLead = self.v_lead
    lead.vLeadK, lead.aLeadK = self.v_lead_k, self.a_lead_k
    lead.aLeadTau = self.a_lead_tau
    lead.trackId = self.track_id


class Radard:
  subscribes = ("can", "carState")
  publishes = ("radarState",)
  trigger = ("can",)
  rate_hz = 20.0

  def __init__(self, CP):
    self.radar = get_radar_interface(CP)(CP)
    self.tracks: dict[int, Track] = {}

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    data = self.radar.update([(m.log_mono_time, can_capnp_to_list(m)) for m in sm.msgs["can"]])
    if data is None:
      return []
    v_ego = float(sm["carState"].vEgo)
    seen = set()
    for p in data.points:
      trk = self.tracks.get(p.track_id)
      if trk is None or p.new_track:
        trk = self.tracks[p.track_id] = Track(p.track_id, v_ego + p.v_rel)
      trk.update(p.d_rel, p.y_rel, p.v_rel, p.a_rel, v_ego)
      seen.add(p.track_id)
    for tid in list(self.tracks):
      if tid not in seen:
        del self.tracks[tid]  # a lead that disappeared is forgotten: a new one starts fresh

    in_lane = sorted((trk for trk in self.tracks.values() if abs(trk.y_rel) < LANE_HALF_WIDTH),
                     key=lambda trk: trk.d_rel)
    msg, rs = new_event("radarState")
    if in_lane:
      in_lane[0].fill(rs.init("leadOne"))
    if len(in_lane) > 1:
      in_lane[1].fill(rs.init("leadTwo"))
    rs.droppedPoints = self.radar.dropped
    errs = rs.init("radarErrors", len(data.errors))
    for i, e in enumerate(data.errors):
      errs[i] = e
    msg.valid = not data.errors and sm.valid["carState"]
    return [("radarState", msg)]


def main(argv: list[str] | None = None) -> int:
  from selfdrive.car.car_helpers import car_daemon_main
  return car_daemon_main("radard", __doc__, Radard, argv)


if __name__ == "__main__":
  raise SystemExit(main())
