"""Lockstep simulator speed, CAN path included (every frame packed, parsed, checked by safety).

One follower and a platoon of five behind the paper's oscillation, linear planner + PI, logs
written. Wall-clock speed (the targets) and CPU-time speed (this process's CPU seconds: what the
code costs when the machine is shared). Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])  # not bench/: bench/can.py would shadow python-can

from tools.sim.lockstep import Platoon, VehicleConfig  # noqa: E402
from tools.sim.scenarios import Oscillation  # noqa: E402

DURATION_S = 60.0


def realtime_x(n_followers: int) -> tuple[float, float]:
  """Simulated seconds per wall second and per CPU second."""
  with tempfile.TemporaryDirectory() as d:
    platoon = Platoon(Oscillation(), [VehicleConfig() for _ in range(n_followers)], DURATION_S, log_root=Path(d))
    t0, c0 = time.perf_counter(), time.process_time()
    platoon.run()
    return DURATION_S / (time.perf_counter() - t0), DURATION_S / (time.process_time() - c0)


def main() -> None:
  one, one_cpu = realtime_x(1)
  five, five_cpu = realtime_x(5)
  print(json.dumps({"lockstep_one_car_realtime_x": round(one, 2), "lockstep_platoon5_realtime_x": round(five, 2),
                    "tick_one_car_us": round(1e6 * 0.01 / one, 1), "lockstep_one_car_cpu_realtime_x": round(one_cpu, 2),
                    "lockstep_platoon5_cpu_realtime_x": round(five_cpu, 2),
                    "tick_one_car_cpu_us": round(1e6 * 0.01 / one_cpu, 1)}))


if __name__ == "__main__":
  main()
