"""pandad's step in one process (MemoryPanda, in-memory bus): ELM327 first, the car's mode from CarParams,
heartbeats tied to controlsd, sendcan gated in a car mode, `can` invalid when the car goes silent."""
import pytest

from panda_shim.panda import MemoryPanda
from panda_shim.pandad import Pandad
from selfdrive.car.honda import hondacan
from selfdrive.common.daemon import StepRunner
from selfdrive.messaging import InMemoryContext, PubMaster, SubMaster, can_list_to_can_capnp, new_message
from tests.controls.helpers import cp as car_params
from tests.panda.safety_harness import Harness
from tools.sim.civic_can import CarInputs, CivicCanEmitter


class Rig:
  def __init__(self):
    self.ctx = InMemoryContext()
    self.panda = MemoryPanda(clock=lambda: self.ctx.now_ns() / 1e9)
    self.pandad = StepRunner(Pandad(self.panda), self.ctx, "pandad")
    self.pm = PubMaster(["sendcan", "controlsState", "longitudinalPlan", "carParams"], context=self.ctx)
    self.sm = SubMaster(["can", "pandaStates"], context=self.ctx)
    self.emit, self.h = CivicCanEmitter(), Harness()
    self.frame, self.out = 0, []

  def run(self, n=1, controls=True, plan=True, car=True, sendcan=None, car_params_msg=False, enabled=False):
    for _ in range(n):
      t = self.frame * 0.01
      self.ctx.set_time(t)
      if car:
        self.panda.deliver(self.emit.frames(self.frame, CarInputs(v=20.0)))
      if controls:
        m = new_message("controlsState")
        m.controlsState.enabled = enabled
        self.pm.send("controlsState", m)
      if plan:
        self.pm.send("longitudinalPlan", new_message("longitudinalPlan"))
      if car_params_msg:
        m = new_message("carParams")
        m.carParams = car_params()
        self.pm.send("carParams", m)
      if sendcan is not None:
        self.pm.send("sendcan", can_list_to_can_capnp(sendcan, "sendcan"))
      self.pandad.run_once(t)
      self.out += self.panda.take_tx()
      self.sm.update(0)
      self.frame += 1
    return self.sm["pandaStates"][0]


def test_elm327_first_then_the_mode_carparams_name():
  r = Rig()
  ps = r.run(10)
  assert (ps.safetyModel, ps.noOutputReason) == ("elm327", "waiting_for_car_params")
  r.run(1, sendcan=hondacan.radar_disable_frames() + [r.h.acc_frame(0.0)])
  r.run(1)
  assert [a for a, _, _ in r.out] == [hondacan.RADAR_UDS_ADDR] * 2   # diagnostics pass, commands do not
  ps = r.run(10, car_params_msg=True)
  assert (ps.safetyModel, ps.safetyParam) == ("hondaBosch", 2)


def test_a_carparams_naming_an_unknown_mode_is_reported():
  r = Rig()
  bad = car_params().as_builder()
  bad.safetyModel = "hondaNidec"
  m = new_message("carParams")
  m.carParams = bad
  r.pm.send("carParams", m)
  ps = r.run(10)
  assert ps.noOutputReason.startswith("bad_safety_model: unknown safety mode 'hondaNidec'")


def test_sendcan_in_a_car_mode_only_while_controlsd_and_the_plan_are_fresh():
  r = Rig()
  r.run(10, car_params_msg=True)
  r.panda.core.safety.controls_allowed = True
  r.out.clear()
  r.run(1, sendcan=[r.h.acc_frame(-1.0)], enabled=True)
  r.run(1)
  assert [a for a, _, _ in r.out] == [0x1DF]
  for controls, plan, reason in [(False, True, "controlsd_not_alive"), (True, False, "plan_stale")]:
    r.run(10, controls=controls, plan=plan)
    r.out.clear()
    r.run(1, controls=controls, plan=plan, sendcan=[r.h.acc_frame(-1.0)])
    ps = r.run(10, controls=controls, plan=plan)
    assert not r.out and ps.noOutputReason == reason
    r.run(5)


@pytest.mark.parametrize("controls,plan,heartbeat", [(True, True, True), (True, False, True), (False, True, False)])
def test_heartbeats_stop_when_controlsd_is_gone(controls, plan, heartbeat):
  r = Rig()
  r.run(10, car_params_msg=True)
  r.run(150, controls=controls, plan=plan)           # the firmware counts seconds without a heartbeat
  assert (r.panda.core.heartbeat_counter == 0) == heartbeat
  r.run(550, controls=controls, plan=plan)
  assert r.sm["pandaStates"][0].safetyModel == ("hondaBosch" if heartbeat else "silent")


def test_heartbeat_before_controlsd_ever_started():
  r = Rig()
  r.run(10, car_params_msg=True, controls=False)
  r.run(700, controls=False)
  assert r.sm["pandaStates"][0].safetyModel == "hondaBosch"   # start-up grace: "not engaged" heartbeats
  assert not r.panda.core.safety.heartbeat_engaged


def test_can_invalid_50ms_after_the_car_goes_silent():
  r = Rig()
  r.run(20)
  assert r.sm["can"] and r.sm.valid["can"]
  r.run(4, car=False)
  assert r.sm.valid["can"]
  r.run(2, car=False)
  assert not r.sm.valid["can"]


def test_can_to_can_follows_the_chain_back_to_the_batch_the_command_came_from():
  """sendcan <- carControl <- carState <- can, by logMonoTime: a command computed from an older batch
  (the chain slower than a batch period) is timed from that batch's frames, not from the newest batch."""
  from panda_shim.pandad import CanToCan
  ctx = InMemoryContext()
  pm = PubMaster(["carState", "carControl"], context=ctx)
  sm = SubMaster(["carState", "carControl"], context=ctx)
  lat = CanToCan()
  assert lat.origin(5_000_000) is None   # nothing known yet: no sample rather than a guess

  def at(t_ms, service=None):
    ctx.t_ns = int(t_ms * 1e6)
    if service is not None:
      pm.send(service, new_message(service))
      sm.update(0)
      lat.note(sm)

  lat.batches.append((int(10e6), 0.0095))   # batch 1 published at 10 ms, its first car frame in at 9.5 ms
  at(11, "carState")
  lat.batches.append((int(20e6), 0.0195))   # batch 2 before controlsd answers batch 1's carState
  at(22, "carControl")                      # computed from the carState of batch 1
  assert lat.origin(int(23e6)) == 0.0095
  at(24, "carState")                        # batch 2's carState, then its carControl
  at(25, "carControl")
  assert lat.origin(int(26e6)) == 0.0195
  assert lat.origin(int(10e6)) is None       # before any carControl


def test_realtime_priority_is_what_the_machine_allows(py_env):
  """SCHED_FIFO where permitted, said in one line; LONGPILOT_REALTIME=0 keeps SCHED_OTHER; a bad value
  is named and changes nothing. Run in a child: the test process itself must stay SCHED_OTHER."""
  import subprocess
  import sys
  code = ("import os; from selfdrive.common.realtime import config_realtime_process as c; "
          "print(c('controlsd'), os.sched_getscheduler(0) == os.SCHED_FIFO, c('loggerd'))")

  def run(value):
    env = dict(py_env, LONGPILOT_REALTIME=value) if value is not None else py_env
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()

  out = run(None)
  probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"   # may this machine?
  if subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0:
    assert out == "SCHED_FIFO 53 True SCHED_OTHER (not a real-time process)"
  else:
    assert out.startswith("SCHED_OTHER (SCHED_FIFO refused: ") and " False " in out
  assert run("0") == "SCHED_OTHER (LONGPILOT_REALTIME=0) False SCHED_OTHER (not a real-time process)"
  assert run("yes") == ("SCHED_OTHER (LONGPILOT_REALTIME='yes': expected 0 or 1) False "
                        "SCHED_OTHER (not a real-time process)")
  one_cpu = subprocess.run([sys.executable, "-c", "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
                            + code.replace("print(", "print(len(os.sched_getaffinity(0)), ")], env=py_env,
                           capture_output=True, text=True, check=True).stdout.strip()
  assert one_cpu == "1 SCHED_OTHER (one CPU: SCHED_FIFO needs at least 2) False SCHED_OTHER (not a real-time process)"
