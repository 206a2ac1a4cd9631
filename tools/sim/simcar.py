"""The simulated Civic as a real-time process on real CAN buses (the manager's sim mode).

Every 10 ms it sends the car's frames (and the lead tracks) on the python-can buses, takes what
pandad sent back, and steps the road (tools/sim/road.py: the scenario lead and the car, the same step
as the lockstep platoon). It publishes simState (ground truth) over ZMQ. The buses are the same CAN
options as pandad's (--channel / --can-context / --can-config). Fault injection for tests: silence
the CAN, corrupt checksums or skip counters on the car's ENGINE_DATA after a given time.
"""
from __future__ import annotations

import argparse
import sys
import time

from opendbc.can.checksums import honda_checksum
from panda_shim.can_config import add_can_args, buses_from_args
from panda_shim.panda import CanPort
from selfdrive.common.daemon import StopFlag
from selfdrive.common.realtime import DT_CTRL, Ratekeeper, config_realtime_process
from selfdrive.messaging import PubMaster
from tools.sim.lockstep import VehicleConfig
from tools.sim.road import Road
from tools.sim.scenarios import SCENARIOS, make_scenario
from tools.sim.simulated_civic import ActuatorModel, ButtonPress

ENGINE_DATA = 0x158
REPRESS_S = 3.0   # not engaged yet (the stack was still starting): press SET again, as a driver would


def _inject(frames, t: float, a) -> list:
  if a.silence_after is not None and t >= a.silence_after:
    return []
  out = []
  for addr, dat, bus in frames:
    if addr == ENGINE_DATA and a.bad_checksum_after is not None and t >= a.bad_checksum_after:
      dat = dat[:-1] + bytes([dat[-1] ^ 0x01])
    if addr == ENGINE_DATA and a.counter_skip_after is not None and t >= a.counter_skip_after:
      dat = dat[:-1] + bytes([dat[-1] ^ 0x10])   # flip a counter bit, then re-sign: only the counter is wrong
      dat = dat[:-1] + bytes([(dat[-1] & 0xF0) | honda_checksum(addr, dat)])
    out.append((addr, dat, bus))
  return out


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="simcar", description=__doc__)
  add_can_args(p, default_interface="udp_multicast")
  p.add_argument("--scenario", choices=[*SCENARIOS, "csv"], default="oscillation")
  p.add_argument("--lead-csv", default=None)
  p.add_argument("--planner", default="linear", help="the follower's planner, to start at its equilibrium gap")
  p.add_argument("--actuator-strength", type=float, default=1.0)
  p.add_argument("--engage-at", type=float, default=2.0, help="s after start: the SET press")
  p.add_argument("--duration", type=float, default=None)
  p.add_argument("--silence-after", type=float, default=None)
  p.add_argument("--bad-checksum-after", type=float, default=None)
  p.add_argument("--counter-skip-after", type=float, default=None)
  p.add_argument("--t-start", type=float, default=None, help="override the scenario's disturbance start, s")
  a = p.parse_args(argv)

  params = {"t_start": a.t_start} if a.t_start is not None and a.scenario != "csv" else {}
  scenario = make_scenario(a.scenario, a.lead_csv, **params)
  road = Road(scenario)
  car = road.add_car(VehicleConfig(a.planner).equilibrium_gap(road.v0), actuator=ActuatorModel(a.actuator_strength),
                     presses=[ButtonPress(a.engage_at)])
  try:
    buses = buses_from_args(a)
  except ValueError as e:
    p.error(str(e))
  print(f"simcar: {config_realtime_process('simcar')}", file=sys.stderr)   # its clock paces every batch
  ports = {bus: CanPort.from_config(cfg) for bus, cfg in buses.items()}
  pm = PubMaster(["simState"])
  stop = StopFlag()
  rk = Ratekeeper(1.0 / DT_CTRL)
  t0 = time.monotonic()
  k = 0
  next_press = a.engage_at + REPRESS_S
  try:
    while not stop.requested:
      t = k * DT_CTRL
      if a.duration is not None and t >= a.duration:
        break
      for addr, dat, bus in _inject(car.frames(t, road.aheads()[0]), t, a):
        ports[bus].send(addr, dat)
      rx = []
      for bus, port in ports.items():
        while (m := port.recv(0)) is not None:
          rx.append((m.arbitration_id, bytes(m.data), bus))
      car.receive(t, rx)
      if not car.engaged and t >= next_press:
        car.presses.append(ButtonPress(t))
        next_press = t + REPRESS_S
      pm.send("simState", road.sim_state(0, t))
      road.advance(t)
      k += 1
      # keep the simulated clock on the wall clock (a late step is not replayed twice)
      rk.keep_time()
      k = max(k, int((time.monotonic() - t0) / DT_CTRL))
  finally:
    for port in ports.values():
      port.shutdown()
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
