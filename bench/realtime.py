"""The real-time stack (manager --sim, every daemon its own process, CAN over udp_multicast) for a
fixed time: controlsd loop jitter, CAN-in -> CAN-out latency inside pandad, CPU per process.
Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[0] = str(REPO)  # not bench/: bench/can.py would shadow python-can

from selfdrive.messaging import SubMaster  # noqa: E402

RUN_S = 25.0
WARMUP_S = 8.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
  fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
  return (int(fields[11]) + int(fields[12])) / CLK_TCK


def main() -> None:
  os.environ["LONGPILOT_PREFIX"] = f"bench-rt-{uuid.uuid4().hex[:8]}"
  env = dict(os.environ, PYTHONPATH=str(REPO))
  port = random.randrange(46000, 60000, 10)
  sm = SubMaster(["processTiming", "pandaStates", "managerState"])
  with tempfile.TemporaryDirectory() as logs:
    proc = subprocess.Popen([sys.executable, "-m", "selfdrive.cli", "manager", "--sim", "--interface", "udp_multicast",
                             "--udp-port", str(port), "--log-root", logs, "--duration", str(RUN_S + 5)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    pids, cpu0, t_cpu0 = {}, {}, None
    timing, panda = {}, None
    while time.monotonic() - t0 < RUN_S:
      sm.update(100)
      if sm.updated["managerState"]:
        pids = {p.name: p.pid for p in sm["managerState"].processes if p.running}
      if t_cpu0 is None and time.monotonic() - t0 > WARMUP_S and pids:
        cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
        t_cpu0 = time.monotonic()
      for m in sm.msgs["processTiming"]:
        timing[m.event.processTiming.name] = m.event.processTiming
      if sm.updated["pandaStates"] and len(sm["pandaStates"]):
        panda = sm["pandaStates"][0]
    cpu = {n: (cpu_seconds(p) - cpu0[n]) / (time.monotonic() - t_cpu0) * 100.0
           for n, p in pids.items() if n in cpu0}
    proc.terminate()
    proc.wait(timeout=30)
  ctl = timing["controlsd"]
  out = {"controlsd_jitter_p50_ms": round(ctl.jitterP50Ms, 3), "controlsd_jitter_p99_ms": round(ctl.jitterMs, 3),
         "can_to_can_p50_ms": round(panda.canToCanP50Ms, 3), "can_to_can_p99_ms": round(panda.canToCanP99Ms, 3),
         "pandad_jitter_p99_ms": round(timing["pandad"].jitterMs, 3)}
  out.update({f"cpu_{n}_pct": round(v, 1) for n, v in sorted(cpu.items())})
  print(json.dumps(out))


if __name__ == "__main__":
  main()
