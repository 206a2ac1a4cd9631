"""pandad (100 Hz): the panda's host side. Publishes `can` (one batch per 10 ms), sends `sendcan`
through the safety model, publishes `pandaStates` at 10 Hz.

Heartbeats go to the panda only while controlsd is alive (controlsState within 50 ms) and the
plan is fresh (longitudinalPlan within 100 ms); without them the safety model stops all output
(no output within HEARTBEAT_TIMEOUT). At start it silences the Bosch radar over UDS in the
diagnostics-only mode, then arms the car's safety mode.
"""
from __future__ import annotations

import argparse
import json

from panda_shim.safety import SafetyMode
from selfdrive.car.honda import hondacan
from selfdrive.messaging import can_capnp_to_list, can_list_to_can_capnp, new_message

CONTROLS_TIMEOUT_S = 0.05
PLAN_TIMEOUT_S = 0.10
SILENCE_STEPS = 10          # 100 ms in ELM327 mode while the radar goes quiet
PANDA_STATES_PERIOD = 10    # steps -> 10 Hz


class Pandad:
  subscribes = ("sendcan", "controlsState", "longitudinalPlan")
  publishes = ("can", "pandaStates")
  trigger = None
  rate_hz = 100.0

  def __init__(self, panda, CP):
    self.panda = panda
    self.CP = CP
    self.frame = 0
    self.no_output_reason = "starting"
    if CP.openpilotLongitudinalControl:
      self.panda.set_safety_mode(SafetyMode.ELM327)
      self.panda.can_send_many(hondacan.radar_disable_frames())
    else:
      self.panda.set_safety_mode(SafetyMode.NO_OUTPUT)

  def _host_ok(self, sm, t: float) -> str:
    """Empty when the host may drive; otherwise why not."""
    if sm.recv_count["controlsState"] == 0 or t - sm.logMonoTime["controlsState"] / 1e9 > CONTROLS_TIMEOUT_S:
      return "controlsd_not_alive"
    if sm.recv_count["longitudinalPlan"] == 0 or t - sm.logMonoTime["longitudinalPlan"] / 1e9 > PLAN_TIMEOUT_S:
      return "plan_stale"
    return ""

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    if self.frame == SILENCE_STEPS and self.CP.openpilotLongitudinalControl:
      self.panda.set_safety_mode(SafetyMode.HONDA_BOSCH_LONG)
    host_problem = self._host_ok(sm, t)
    if not host_problem:
      self.panda.send_heartbeat()
    for m in sm.msgs["sendcan"]:
      self.panda.can_send_many(can_capnp_to_list(m, "sendcan"))
    out = [("can", can_list_to_can_capnp(self.panda.can_recv()))]

    h = self.panda.health()
    if h.relay_malfunction:
      reason = "relay_malfunction"
    elif h.heartbeat_lost:
      reason = f"heartbeat_lost:{host_problem or 'recovered'}"
    elif self.frame < SILENCE_STEPS:
      reason = "starting"
    elif host_problem:
      reason = host_problem
    elif not h.controls_allowed:
      reason = "controls_not_allowed"
    else:
      reason = ""
    self.no_output_reason = reason
    if self.frame % PANDA_STATES_PERIOD == 0:
      msg = new_message("pandaStates", 1)
      ps = msg.pandaStates[0]
      ps.safetyModel, ps.controlsAllowed = h.safety_mode, h.controls_allowed
      ps.txBlocked, ps.txSent, ps.rxInvalid, ps.rxCount = h.tx_blocked, h.tx_sent, h.rx_invalid, h.rx_count
      ps.heartbeatLost, ps.relayMalfunction, ps.busErrors = h.heartbeat_lost, h.relay_malfunction, h.bus_errors
      ps.gasPressed, ps.brakePressed = h.gas_pressed, h.brake_pressed
      ps.noOutputReason = reason
      out.append(("pandaStates", msg))
    self.frame += 1
    return out


def parse_channels(items: list[str]) -> dict[int, str]:
  """['0=can0', '1=can1'] -> {0: 'can0', 1: 'can1'}."""
  out = {}
  for item in items:
    bus, sep, channel = item.partition("=")
    if not sep or not bus.isdigit():
      raise ValueError(f"--channel {item!r}: expected BUS=CHANNEL, e.g. 1=can1")
    out[int(bus)] = channel
  return out


def main(argv: list[str] | None = None) -> int:
  from panda_shim.panda import DEFAULT_CHANNELS, Panda
  from selfdrive.car.car_helpers import add_car_args, car_params_from_args
  from selfdrive.common.daemon import run_daemon
  p = argparse.ArgumentParser(prog="pandad", description=__doc__)
  p.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, udp_multicast, ...)")
  p.add_argument("--channel", action="append", default=[], metavar="BUS=CHANNEL",
                 help="panda bus -> python-can channel (repeatable; default 0=can0 1=can1 2=can2)")
  p.add_argument("--bus-kwargs", default="{}", help="JSON of extra python-can Bus arguments")
  add_car_args(p)
  a = p.parse_args(argv)
  panda = Panda(a.interface, parse_channels(a.channel) or DEFAULT_CHANNELS, json.loads(a.bus_kwargs))
  try:
    return run_daemon(Pandad(panda, car_params_from_args(a)), name="pandad")
  finally:
    panda.close()


if __name__ == "__main__":
  raise SystemExit(main())
