"""longpilot sweep throughput: the same sweep on 2 local processes and on a Dask LocalCluster (2 worker processes x
1 thread), stream and full metrics, configs/s and CPU seconds. 5 followers, the paper's oscillation, 60 s each.
Last line: one flat JSON object.
"""
from __future__ import annotations

import json
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])  # not bench/: bench/can.py would shadow python-can

GRID = ["--grid", "computeGbScale=2,3,4,5", "--grid", "kp_scale=0.5,1,2,3", "--followers", "5", "--duration", "60",
        "--no-progress", "--no-report"]


def cpu_s() -> float:
  r, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
  return r.ru_utime + r.ru_stime + c.ru_utime + c.ru_stime


def run(args: list[str]) -> tuple[float, float, int]:
  from selfdrive.cli import main
  with tempfile.TemporaryDirectory() as d:
    out = Path(d) / "s"
    t0, c0 = time.monotonic(), cpu_s()
    assert main(["sweep", *GRID, *args, "--out", str(out)]) == 0
    info = json.loads((out / "sweep.json").read_text())
    return time.monotonic() - t0, cpu_s() - c0, info["n_configs"]


def main() -> None:
  from distributed import LocalCluster
  out = {}
  for metrics in ("stream", "full"):
    wall, _, n = run(["--metrics", metrics, "--workers", "2"])
    out[f"local_{metrics}_configs_per_s"] = round(n / wall, 3)
  with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                    host="127.0.0.1") as cluster:
    wall, _, n = run(["--metrics", "stream", "--scheduler", cluster.scheduler_address])
    out["localcluster_stream_configs_per_s"] = round(n / wall, 3)
  wall, cpu, n = run(["--metrics", "stream", "--workers", "1"])
  out["in_process_stream_configs_per_s"] = round(n / wall, 3)
  out["in_process_stream_cpu_s_per_config"] = round(cpu / n, 3)
  out["configs"] = n
  with open("/proc/loadavg") as f:
    out["load_avg_1min_x"] = float(f.read().split()[0])
  print(json.dumps(out))


if __name__ == "__main__":
  main()
