"""Re-drive a CAN-only capture: what would the stack have commanded on this drive?

The recorded car-side frames are handed to the full stack (pandad with its safety model, card,
radard, plannerd, controlsd) in 10 ms batches, exactly as the car would; the stack's outputs
(carState, radarState, longitudinalPlan, carControl, controlsState, sendcan, ...) are written as
an rlog route. Open loop: the recording does not react to the commands. Engagement follows the
drive's own cruise buttons.
"""
from __future__ import annotations

from pathlib import Path

from selfdrive.common.realtime import DT_CTRL
from tools.replay.can_capture import CanFrames, check_dbc_matches
from tools.sim.lockstep import VehicleConfig, VehicleStack


class RecordedCar:
  """A recording in the car's place: frames(t) gives the frames of t's 10 ms slot."""

  def __init__(self, frames: CanFrames):
    self.slots = {round((t0 - frames.t[0]) / DT_CTRL): batch for t0, batch in frames.batches(DT_CTRL)}
    self.n_slots = max(self.slots) + 1 if self.slots else 0
    self.t0 = float(frames.t[0]) if len(frames) else 0.0
    self.sent: list[tuple[float, tuple]] = []

  def frames(self, t: float, lead=None) -> list[tuple[int, bytes, int]]:
    return self.slots.get(round(t / DT_CTRL), [])

  def receive(self, t: float, frames) -> None:
    self.sent.extend((t, f) for f in frames)


def redrive(frames: CanFrames, out: Path, cfg: VehicleConfig, CP=None, route: str = "redrive") -> tuple[Path, int]:
  """Run the stack on `frames`; returns (route path, frames the safety model let out)."""
  CP = CP if CP is not None else cfg.car_params()
  check_dbc_matches(frames, str(CP.dbcName))
  car = RecordedCar(frames)
  stack = VehicleStack(1, cfg, car, Path(out), CP=CP, route=route)
  try:
    for k in range(car.n_slots):
      stack.tick(k * DT_CTRL, None)
  finally:
    stack.close()
  return Path(out) / route, len(car.sent)
