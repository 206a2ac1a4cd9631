"""Messaging benchmark: a carState-sized message between two OS processes over ZMQ.

Latency: the publisher stamps logMonoTime (CLOCK_MONOTONIC is shared by all processes); the
subscriber measures receive time - logMonoTime. Throughput: the publisher sends as fast as it can
for a fixed time; we count what the subscriber received. Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[0] = str(REPO)  # not bench/: bench/can.py would shadow python-can

from selfdrive.messaging import SubMaster  # noqa: E402

PUB = textwrap.dedent("""
  import sys, time
  from selfdrive.messaging import PubMaster, new_message
  mode, n = sys.argv[1], int(sys.argv[2])
  pm = PubMaster(['carState'])
  time.sleep(0.5)
  def msg(i):
    m = new_message('carState')
    cs = m.carState
    cs.vEgo = i; cs.aEgo = 0.1; cs.vEgoRaw = i; cs.gasPressed = False; cs.brakePressed = False
    cs.cruiseState.enabled = True; cs.cruiseState.available = True; cs.cruiseState.speed = 30.0
    cs.canValid = True
    return m
  for i in range(n):
    pm.send('carState', msg(float(i)))
    if mode == 'latency':
      time.sleep(0.002)
""")


def run(mode: str, n: int) -> tuple[list[float], float, int]:
  env = dict(os.environ, PYTHONPATH=str(REPO), LONGPILOT_PREFIX=f"bench-{uuid.uuid4().hex[:8]}")
  os.environ["LONGPILOT_PREFIX"] = env["LONGPILOT_PREFIX"]
  sm = SubMaster(["carState"])
  proc = subprocess.Popen([sys.executable, "-c", PUB, mode, str(n)], env=env)
  lat_us, count, t_first, t_last = [], 0, None, None
  deadline = time.monotonic() + 30
  try:
    while time.monotonic() < deadline:
      for m in sm.sock["carState"].recv_all():
        now = time.monotonic_ns()
        count += 1
        t_first = t_first or now
        t_last = now
        if mode == "latency":
          lat_us.append((now - m.event.logMonoTime) / 1e3)
      if proc.poll() is not None and count and time.monotonic_ns() - t_last > 300e6:
        break
      sm.context.wait([sm.sock["carState"]], 50)
  finally:
    proc.kill()
    proc.wait()
  dur = (t_last - t_first) / 1e9 if count > 1 else float("nan")
  return lat_us, dur, count


def pct(xs: list[float], q: float) -> float:
  xs = sorted(xs)
  return xs[min(len(xs) - 1, int(q * (len(xs) - 1)))]


def main() -> None:
  lat, _, _ = run("latency", 3000)
  _, dur, count = run("throughput", 100_000)
  out = {
    "latency_p50_us": round(pct(lat, 0.50), 1),
    "latency_p99_us": round(pct(lat, 0.99), 1),
    "latency_samples": len(lat),
    "throughput_msgs_per_s": round((count - 1) / dur),
    "throughput_received": count,
  }
  print(json.dumps(out))


if __name__ == "__main__":
  main()
