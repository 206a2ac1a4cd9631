"""pandad (100 Hz): the panda's host side. Publishes `can` (one batch per 10 ms), sends `sendcan`
through the safety model, publishes `pandaStates` at 10 Hz. It knows buses and safety, not cars.

Safety mode, as openpilot's pandad: ELM327 (param 1) at start, so the car port can silence ECUs over
UDS (card's CarInterface.init); then the mode and param of the car's CarParams (safetyModel,
safetyParam: hondaBosch + HONDA_PARAM_BOSCH_LONG for us) as soon as card publishes them, which it does
once the port's start-up is done.

Heartbeats carry controlsd's "enabled" (the firmware clears controls after 3 s of disagreement) and,
in the car's mode, stop the moment controlsd is gone (no controlsState for 50 ms); without them the
firmware goes SILENT after 5 s. Before controlsd has ever been seen, and in the diagnostic start-up
mode, pandad heartbeats as "not engaged" (nothing can be commanded then). In a car mode
sendcan is forwarded only while controlsd is alive and the plan fresh (longitudinalPlan within 80 ms),
so a dead controlsd or plannerd stops our commands within 100 ms; in the diagnostic start-up mode the
safety model itself allows nothing but diagnostics. `--forward` (the device inline between car and
camera): bus 0 <-> 2 through the mode's fwd hook.
"""
from __future__ import annotations

import argparse
import json
import math
import select
import sys
import time
from bisect import bisect_left
from collections import deque

from panda_shim.safety import SafetyMode, is_car_safety_mode, parse_safety_mode
from selfdrive.messaging import can_capnp_to_list, can_list_to_can_capnp, new_event

CONTROLS_TIMEOUT_S = 0.05
PLAN_TIMEOUT_S = 0.08       # 1.6 plan periods: a dead plannerd stops output within 100 ms
CAN_SILENT_S = 0.05         # no frame from the car for this long: `can` goes invalid (the car is silent)
PANDA_STATES_PERIOD = 10    # steps -> 10 Hz
ELM327_PARAM_NO_MULTIPLEXING = 1
# Real time (run_pandad): a `can` batch goes out when the car's frames arrive, not at pandad's own tick
# (which waited 0-10 ms for its phase). Once a car frame wakes it, pandad takes the rest of the car's
# burst: frames until none came for RX_QUIET_S, at most RX_GATHER_S. Batches are at least RX_MIN_GAP
# periods apart (a car whose ECUs send out of phase must not wake card more often than ~100 Hz); with no
# frame for RX_DEADLINE periods it publishes anyway (the car went quiet: `can` goes on, invalid after
# CAN_SILENT_S).
RX_QUIET_S = 0.0002
RX_GATHER_S = 0.001
RX_MIN_GAP = 0.8
RX_DEADLINE = 1.5


class CanToCan:
  """The CAN-in -> CAN-out latency of real time: from the kernel's receive time of the earliest car
  frame of the `can` batch a command was computed from to pandad handing the command's frames to the bus.
  The batch is found by logMonoTime down the chain sendcan <- carControl <- carState <- can: each
  stage computes from the latest input published before its own output (card's carState from the
  batch, controlsd's carControl from the carState, card's sendcan from the carControl), so nothing is
  assumed about how fast the chain is."""

  def __init__(self, keep: int = 64):
    self.batches: deque[tuple[int, float]] = deque(maxlen=keep)   # (can published, ns; car frame arrival, s)
    self.states: deque[int] = deque(maxlen=keep)     # carState logMonoTime, ns
    self.controls: deque[int] = deque(maxlen=keep)   # carControl logMonoTime, ns

  def note(self, sm) -> None:
    self.states.extend(m.log_mono_time for m in sm.msgs["carState"])
    self.controls.extend(m.log_mono_time for m in sm.msgs["carControl"])

  @staticmethod
  def _latest_before(times, t_ns: int | None) -> int | None:
    """The index of the latest time before t_ns (None: none, or t_ns is None)."""
    i = bisect_left(times, t_ns) if t_ns is not None else 0
    return i - 1 if i > 0 else None

  def origin(self, sendcan_ns: int) -> float | None:
    """The arrival time (monotonic s) of the car frames `sendcan_ns`'s command came from; None when
    the chain is not (or no longer) known."""
    k = self._latest_before(self.controls, sendcan_ns)
    c = self._latest_before(self.states, self.controls[k] if k is not None else None)
    b = self._latest_before([p for p, _ in self.batches], self.states[c] if c is not None else None)
    return self.batches[b][1] if b is not None else None


class Pandad:
  subscribes = ("sendcan", "controlsState", "longitudinalPlan", "carParams")
  publishes = ("can", "pandaStates")
  trigger = None
  rate_hz = 100.0

  def __init__(self, panda):
    self.panda = panda
    self.frame = 0
    self.armed: tuple[SafetyMode, int] | None = None
    self.arm_error = ""
    self.car_params_tried = 0
    self.no_output_reason = "starting"
    self.last_car_frame_t: float | None = None
    self.can_to_can_ms: deque[float] = deque(maxlen=2000)
    self.forwarded = 0
    self.panda.set_safety_mode(SafetyMode.ELM327, ELM327_PARAM_NO_MULTIPLEXING)

  @property
  def car_mode(self) -> bool:
    return is_car_safety_mode(self.panda.core.safety.mode)

  def _host_ok(self, sm, t: float) -> str:
    """Empty when the host may drive; otherwise why not."""
    if sm.recv_count["controlsState"] == 0 or t - sm.logMonoTime["controlsState"] / 1e9 > CONTROLS_TIMEOUT_S:
      return "controlsd_not_alive"
    if sm.recv_count["longitudinalPlan"] == 0 or t - sm.logMonoTime["longitudinalPlan"] / 1e9 > PLAN_TIMEOUT_S:
      return "plan_stale"
    return ""

  def forward(self, sm, t: float, latency: CanToCan | None = None) -> None:
    """Send the received sendcan through the safety model; in a car mode only while the host is healthy.
    With `latency` (real time), each command's CAN-in -> CAN-out time is recorded."""
    if not sm.msgs["sendcan"] or (self.car_mode and self._host_ok(sm, t)):
      return   # a dead controlsd or plannerd: nothing goes out, heartbeat or not
    for m in sm.msgs["sendcan"]:
      frames = can_capnp_to_list(m, "sendcan")
      self.forwarded += self.panda.can_send_many(frames)
      if latency is not None and self.car_mode:
        origin = latency.origin(m.log_mono_time)
        if origin is not None:
          self.can_to_can_ms.append((time.monotonic() - origin) * 1000.0)

  def step(self, sm, t: float) -> list[tuple[str, object]]:
    self.forward(sm, t)
    return self.rx_step(sm, t)

  def _arm(self, sm) -> None:
    """The car's safety mode from CarParams, once (as openpilot's pandad: set when CarParams arrive).
    A CarParams naming an unknown mode is reported and tried again only when new CarParams come."""
    if self.armed is not None or sm.recv_count["carParams"] == self.car_params_tried:
      return
    self.car_params_tried = sm.recv_count["carParams"]
    CP = sm["carParams"]
    try:
      mode, param = parse_safety_mode(str(CP.safetyModel), int(CP.safetyParam))
      self.panda.set_safety_mode(mode, param)
      self.armed, self.arm_error = (mode, param), ""
    except ValueError as e:
      self.arm_error = f"bad_safety_model: {e}"

  def _heartbeat(self, sm, host_problem: str) -> None:
    if host_problem != "controlsd_not_alive":
      self.panda.send_heartbeat(bool(sm["controlsState"].enabled))
    elif sm.recv_count["controlsState"] == 0 or not self.car_mode:
      # start-up (controlsd not there yet, or the diagnostic mode while card silences the radar):
      # "not engaged" heartbeats, which allow nothing; the panda must not fall SILENT before it is armed
      self.panda.send_heartbeat(False)

  def rx_step(self, sm, t: float, frames: list | None = None) -> list[tuple[str, object]]:
    """The 10 ms part: arm the car's mode, heartbeat, publish what the car sent (`frames`: already
    read with can_recv; None: read now), pandaStates."""
    self._arm(sm)
    host_problem = self._host_ok(sm, t)
    self._heartbeat(sm, host_problem)
    if frames is None:
      frames = self.panda.can_recv()
    for _, _, bus in frames:
      if bus < 128:   # a frame from the car, not an echo of ours
        self.last_car_frame_t = t
        break
    can_msg = can_list_to_can_capnp(frames)
    # pandad is the first to know the car went quiet: say so at once, before the parser's timeouts
    can_msg.valid = self.last_car_frame_t is not None and t - self.last_car_frame_t <= CAN_SILENT_S
    out = [("can", can_msg)]

    core = self.panda.core   # the reason every step, the whole health only for pandaStates (10 Hz)
    if core.safety.relay_malfunction:
      reason = "relay_malfunction"
    elif core.heartbeat_lost:
      reason = f"heartbeat_lost:{host_problem or 'recovered'}"
    elif self.armed is None:
      reason = self.arm_error or "waiting_for_car_params"
    elif host_problem:
      reason = host_problem
    elif not core.safety.controls_allowed:
      reason = "controls_not_allowed"
    else:
      reason = ""
    self.no_output_reason = reason
    if self.frame % PANDA_STATES_PERIOD == 0:
      h = self.panda.health()
      msg, states = new_event("pandaStates", 1)
      ps = states[0]
      ps.safetyModel, ps.safetyParam, ps.controlsAllowed = h.safety_mode, h.safety_param, h.controls_allowed
      ps.txBlocked, ps.txSent, ps.rxInvalid, ps.rxCount = h.tx_blocked, h.tx_sent, h.rx_invalid, h.rx_count
      ps.heartbeatLost, ps.relayMalfunction, ps.busErrors = h.heartbeat_lost, h.relay_malfunction, h.bus_errors
      ps.gasPressed, ps.brakePressed = h.gas_pressed, h.brake_pressed
      ps.safetyRxChecksInvalid, ps.forwardedCount = h.rx_checks_invalid, h.forwarded
      ps.noOutputReason = reason
      if self.can_to_can_ms:
        lat = sorted(self.can_to_can_ms)
        ps.canToCanP50Ms, ps.canToCanP99Ms = lat[len(lat) // 2], lat[int(0.99 * (len(lat) - 1))]
      out.append(("pandaStates", msg))
    self.frame += 1
    return out


def run_pandad(step: Pandad) -> int:
  """Real time: a sendcan is forwarded the moment it arrives; a `can` batch is published as soon as the
  car's burst is in (RX_QUIET_S without a frame), else every RX_DEADLINE periods; on a
  bus that cannot be polled (python-can's virtual), every period. A stop request (SIGTERM, SIGINT, the
  manager gone) ends the loop before anything else is sent."""
  import zmq

  from selfdrive.common.daemon import StopFlag
  from selfdrive.common.realtime import Ratekeeper, config_realtime_process, timing_message
  from selfdrive.messaging import PubMaster, SubMaster
  stop = StopFlag()
  # before any socket: ZMQ's I/O thread, which moves every message, inherits the policy when it starts
  print(f"pandad: {config_realtime_process('pandad')}", file=sys.stderr)
  # carState and carControl only for the latency's chain (CanToCan), not for the step
  sm = SubMaster(list(step.subscribes) + ["carState", "carControl"], poll=["sendcan"])
  pm = PubMaster(list(step.publishes))
  timing = PubMaster(["processTiming"], name="pandad")
  latency = CanToCan()
  fds = step.panda.rx_fds()
  poller = zmq.Poller()
  poller.register(sm.sock["sendcan"].sock, zmq.POLLIN)
  for fd in fds:
    poller.register(fd, zmq.POLLIN)
  period = 1.0 / step.rate_hz
  deadline = (RX_DEADLINE if fds else 1.0) * period
  rk, last_report = Ratekeeper(step.rate_hz), 0.0
  last_rx = time.monotonic()
  pending: list = []
  first_seen = first_arrival = None   # when pandad saw the batch's first car frame; its kernel receive time
  while not stop.requested:
    # a burst taken: publish once the minimum gap has passed; none yet: at the deadline
    wake_at = last_rx + (RX_MIN_GAP * period if first_seen is not None else deadline)
    # whole milliseconds, rounded up: zmq would round 0.9 ms down to a busy poll
    events = dict(poller.poll(math.ceil(max(0.0, wake_at - time.monotonic()) * 1000.0)))
    if stop.requested:
      break
    sm.update(0)
    latency.note(sm)
    step.forward(sm, time.monotonic(), latency)
    if fds and any(fd in events for fd in fds):
      got = step.panda.can_recv()
      pending += got
      if first_seen is None and any(bus < 128 for _, _, bus in got):
        first_seen, stamp = time.monotonic(), step.panda.rx_first_timestamp
        # the kernel's receive time, moved from the wall clock to the monotonic one
        first_arrival = first_seen - max(0.0, time.time() - stamp) if stamp else first_seen
        # the rest of the burst (select: sub-millisecond waits, which zmq's poll rounds to whole ms)
        while time.monotonic() - first_seen < RX_GATHER_S and select.select(fds, [], [], RX_QUIET_S)[0]:
          pending += step.panda.can_recv()
        wake_at = max(time.monotonic(), last_rx + RX_MIN_GAP * period)
    now = time.monotonic()
    if now < wake_at:
      continue
    last_rx = now
    rk.mark(now)
    sm.msgs["sendcan"] = []
    frames = pending + step.panda.can_recv() if fds else None
    pending = []
    for service, msg in step.rx_step(sm, now, frames):
      if service == "can":
        latency.batches.append((time.monotonic_ns(), first_arrival if first_arrival is not None else now))
      pm.send(service, msg)
    first_seen = first_arrival = None
    if now - last_report >= 1.0 and rk.periods:
      last_report = now
      timing.send("processTiming", timing_message("pandad", rk))
  return 0


def main(argv: list[str] | None = None) -> int:
  import can

  from panda_shim.can_config import add_can_args, buses_from_args, describe
  from panda_shim.panda import Panda
  p = argparse.ArgumentParser(prog="pandad", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  add_can_args(p)
  p.add_argument("--bus-kwargs", default="{}", help="JSON of extra python-can Bus arguments for --channel buses")
  p.add_argument("--forward", action="store_true",
                 help="the device sits inline (harness between car and camera): forward bus 0 <-> bus 2")
  a = p.parse_args(argv)
  try:
    kwargs = json.loads(a.bus_kwargs)
    if not isinstance(kwargs, dict):
      raise ValueError(f"--bus-kwargs {a.bus_kwargs!r}: expected a JSON object")
    buses = buses_from_args(a, kwargs)
  except (ValueError, json.JSONDecodeError) as e:
    print(f"pandad: {e}", file=sys.stderr)
    return 2
  try:
    panda = Panda(buses=buses, forwarding=a.forward)
  except (can.CanError, OSError, ValueError, ImportError) as e:
    print(f"pandad: cannot open the CAN buses ({describe(buses)}): {e}", file=sys.stderr)
    return 1
  try:
    return run_pandad(Pandad(panda))
  finally:
    panda.close()


if __name__ == "__main__":
  raise SystemExit(main())
