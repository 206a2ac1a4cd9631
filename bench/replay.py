"""Replay benchmark: process replay of card, plannerd and controlsd on a 10-minute simulated drive,
and export (route -> table) throughput. The drive is made by the lockstep simulator in the same run.
process_replay_10min_s is wall time, reading the log included; process_replay_10min_cpu_s the same span
in this process's CPU seconds (what it costs when the machine is shared).
Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])  # not bench/: bench/can.py would shadow python-can

from tools.lib.logreader import LogReader  # noqa: E402
from tools.replay.export import acc_table  # noqa: E402
from tools.replay.process_replay import ReplayLog, check_process  # noqa: E402
from tools.sim.lockstep import Platoon, VehicleConfig  # noqa: E402
from tools.sim.scenarios import Sine  # noqa: E402

DRIVE_S = 600.0


def main() -> None:
  with tempfile.TemporaryDirectory() as d:
    Platoon(Sine(v0=25.0, amplitude=3.0, frequency_hz=0.02, t_start=10.0), [VehicleConfig("mpc")], DRIVE_S,
            log_root=Path(d)).run()
    route = Path(d) / "vehicle1" / "vehicle1"
    t0, c0 = time.perf_counter(), time.process_time()
    log = ReplayLog(LogReader(route).raw())   # read and parsed once for the three, as `replay process` does
    read_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    results = [check_process(name, log) for name in ("card", "plannerd", "controlsd")]
    replay_s, cpu_s = time.perf_counter() - t1, time.process_time() - c0
    assert all(r.ok for r in results), [r.report() for r in results]
    t0 = time.perf_counter()
    table = acc_table(LogReader(route))
    export_s = time.perf_counter() - t0
  print(json.dumps({"process_replay_10min_s": round(replay_s + read_s, 2), "log_read_10min_s": round(read_s, 2),
                    "process_replay_10min_cpu_s": round(cpu_s, 2),
                    "export_rows_per_s": round(len(table["t_s"]) / export_s),
                    "export_rows": len(table["t_s"])}))


if __name__ == "__main__":
  main()
