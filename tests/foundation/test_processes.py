"""Real OS processes over real ZMQ sockets: pub/sub, a publisher that dies, loggerd kill -9."""
import signal
import subprocess
import textwrap
import time
import warnings

import pytest

from selfdrive.messaging import SubMaster
from tests.conftest import PYTHON
from tools.lib.logreader import LogReader, LogWarning

PUBLISHER = textwrap.dedent("""
  import sys, time
  from selfdrive.messaging import PubMaster, new_message
  pm = PubMaster(['carState'])
  n = int(sys.argv[1])
  for i in range(n):
    m = new_message('carState'); m.carState.vEgo = float(i)
    pm.send('carState', m)
    time.sleep(0.01)
""")


def _spawn(code, env, *args):
  return subprocess.Popen([PYTHON, "-c", code, *map(str, args)], env=env)


def test_pubsub_between_processes(py_env):
  sm = SubMaster(["carState"])
  proc = _spawn(PUBLISHER, py_env, 300)
  try:
    seen, deadline = [], time.monotonic() + 10
    while time.monotonic() < deadline and len(seen) < 50:
      sm.update(100)
      if sm.updated["carState"]:
        seen.append(sm["carState"].vEgo)
    assert len(seen) >= 50
    assert seen == sorted(seen)  # in order
    assert sm.alive["carState"]
  finally:
    proc.kill()
    proc.wait()


def test_alive_goes_false_when_publisher_process_dies(py_env):
  sm = SubMaster(["carState"])
  proc = _spawn(PUBLISHER, py_env, 100000)
  try:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not sm.freq_ok["carState"]:
      sm.update(100)
    assert sm.alive["carState"] and sm.freq_ok["carState"]
    proc.kill()
    proc.wait()
    t_kill = time.monotonic()
    while sm.alive["carState"] and time.monotonic() - t_kill < 2:
      sm.update(10)
    # 10 expected periods at 100 Hz = 0.1 s (plus scheduling slack)
    assert not sm.alive["carState"]
    assert time.monotonic() - t_kill < 0.3
    # and it comes back
    proc = _spawn(PUBLISHER, py_env, 100000)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not sm.alive["carState"]:
      sm.update(100)
    assert sm.alive["carState"]
  finally:
    proc.kill()
    proc.wait()


def test_loggerd_kill9_loses_at_most_last_second(py_env, tmp_path):
  logger = subprocess.Popen([PYTHON, "-m", "selfdrive.loggerd.loggerd", "--root", str(tmp_path), "--route", "r"],
                            env=py_env, stdout=subprocess.PIPE, text=True)
  assert "loggerd: writing" in logger.stdout.readline()
  time.sleep(0.3)
  pub = _spawn(PUBLISHER, py_env, 100000)
  try:
    time.sleep(3.0)
    sent_until = time.monotonic()
    logger.send_signal(signal.SIGKILL)
    logger.wait()
  finally:
    pub.kill()
    pub.wait()
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", LogWarning)
    events = list(LogReader(tmp_path / "r"))
  assert events, "nothing readable after kill -9"
  last_logged = max(e.logMonoTime for e in events) / 1e9
  assert sent_until - last_logged <= 1.0, f"lost {sent_until - last_logged:.2f} s"
  vs = [e.carState.vEgo for e in events if e.which() == "carState"]
  assert vs == sorted(vs) and len(vs) > 100
  # the reader warned about the unfinished tail instead of raising
  assert all(issubclass(w.category, LogWarning) for w in caught)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_loggerd_clean_shutdown_finishes_the_file(py_env, tmp_path, sig):
  logger = subprocess.Popen([PYTHON, "-m", "selfdrive.loggerd.loggerd", "--root", str(tmp_path), "--route", "r"],
                            env=py_env, stdout=subprocess.PIPE, text=True)
  logger.stdout.readline()
  pub = _spawn(PUBLISHER, py_env, 100)
  pub.wait()
  time.sleep(0.2)
  logger.send_signal(sig)
  assert logger.wait(timeout=5) == 0
  with warnings.catch_warnings():
    warnings.simplefilter("error", LogWarning)  # a finished file reads without any warning
    events = list(LogReader(tmp_path / "r"))
  assert len(events) > 50
