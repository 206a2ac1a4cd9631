"""pandad in its own process, the car side in this one: frames both ways, safety enforced.
Shared by the udp_multicast test (here) and the SocketCAN test (vcan, native or in the VM)."""
import subprocess
import time

from panda_shim.panda import CanPort
from selfdrive.car.honda.values import CruiseButtons
from selfdrive.messaging import PubMaster, SubMaster, can_list_to_can_capnp, new_message
from tests.conftest import PYTHON
from tests.panda.safety_harness import Harness
from tools.sim.civic_can import CarInputs, CivicCanEmitter

STARTUP_TIMEOUT_S = 120.0   # Python is ~15x slower inside the VM


def pandad_roundtrip(interface: str, channels: dict[int, str], env: dict) -> None:
  args = [PYTHON, "-m", "panda_shim.pandad", "--interface", interface]
  for b, ch in channels.items():
    args += ["--channel", f"{b}={ch}"]
  sm = SubMaster(["can", "pandaStates"])
  pm = PubMaster(["sendcan", "controlsState", "longitudinalPlan"])
  proc = subprocess.Popen(args, env=env)
  car = CanPort(interface, channels[1])
  emit, h = CivicCanEmitter(), Harness()
  try:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while sm.recv_count["pandaStates"] == 0:
      assert time.monotonic() < deadline and proc.poll() is None, "pandad did not start"
      sm.update(100)
    inputs = CarInputs(v=20.0)
    car_frames = []   # packed up front: the car side must keep its real rates even in the slow VM
    for frame in range(400):
      # SET, and SET again (as a driver would) in case the slow VM made the safety refuse the first
      pressed = 180 <= frame < 188 or 250 <= frame < 258
      inputs.buttons = CruiseButtons.DECEL_SET if pressed else CruiseButtons.NONE
      car_frames.append(emit.frames(frame, inputs))
    seen_ids, states, car_rx = set(), [], []
    t0 = time.monotonic()
    for frame in range(400):
      for addr, dat, _ in car_frames[frame]:
        car.send(addr, dat)
      pm.send("controlsState", new_message("controlsState"))
      if frame % 5 == 0:
        pm.send("longitudinalPlan", new_message("longitudinalPlan"))
      if frame > 300:
        pm.send("sendcan", can_list_to_can_capnp([h.acc_frame(-1.0), (0x123, bytes(8), 1)], "sendcan"))
      sm.update(0)
      for m in sm.msgs["can"]:
        seen_ids |= {c.address for c in m.event.can}
      if sm.updated["pandaStates"]:
        states.append(sm["pandaStates"][0])
      while (m := car.recv(0)) is not None:
        car_rx.append((frame, m.arbitration_id))
      time.sleep(max(0.0, t0 + (frame + 1) * 0.01 - time.monotonic()))
    loop_s = time.monotonic() - t0
    for _ in range(20):   # drain, the host still alive
      pm.send("controlsState", new_message("controlsState"))
      pm.send("longitudinalPlan", new_message("longitudinalPlan"))
      sm.update(20)
      if sm.updated["pandaStates"]:
        states.append(sm["pandaStates"][0])
      while (m := car.recv(0)) is not None:
        car_rx.append((400, m.arbitration_id))
    assert {0x158, 0x17C, 0x296, 0x326} <= seen_ids                 # the car's frames reached the host
    assert 0x18DAB0F1 in {a for _, a in car_rx}                        # UDS to the radar went out
    assert states[-1].safetyModel == "HONDA_BOSCH_LONG" and states[-1].controlsAllowed, (loop_s, states[-1])
    assert 0x1DF in {a for f, a in car_rx if f > 300}                  # the allowed command reached the car
    assert 0x123 not in {a for _, a in car_rx}                         # the disallowed one never did
    assert states[-1].txBlocked > 0
  finally:
    proc.terminate()
    assert proc.wait(timeout=30) == 0
    car.shutdown()
