"""The whole test suite, as the README's test command and CI run it.

1. Every test except the SocketCAN ones, natively: first the compute-bound directories (simulation,
   analysis, sweeps, real data, controls, CAN, replay, fuzz) on every core (pytest-xdist, a file per
   worker so module fixtures run once), then the directories whose tests time real processes, sockets and
   kills (foundation, panda, car, realtime) one at a time, on a machine nothing else loads.
2. The SocketCAN (vcan) tests: natively when this kernel has vcan (vcan0..2 are created), otherwise
   inside the QEMU VM harness (tools/vcan_vm), installing qemu and busybox with apt-get if needed.
   Skipped only when neither is possible, with the reason printed.
pytest's exit code 5 (no tests collected) counts as a failure.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VCAN_TESTS = "tests/vcan"
# no test here measures wall-clock behaviour of processes, sockets or signals: safe to run side by side
PARALLEL_DIRS = ["tests/sim", "tests/analysis", "tests/sweep", "tests/realdata", "tests/controls", "tests/opendbc",
                 "tests/replay", "tests/fuzz"]


def pytest(args: list[str]) -> int:
  cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args]
  print("+", " ".join(cmd), flush=True)
  rc = subprocess.call(cmd, cwd=REPO)
  if rc == 5:
    print("run_all: pytest collected no tests: failing", file=sys.stderr)
    return 1
  return rc


def native_vcan() -> bool:
  if all(Path(f"/sys/class/net/vcan{i}").exists() for i in range(3)):
    return True
  if os.geteuid() != 0 or shutil.which("ip") is None:
    return False
  if shutil.which("modprobe"):
    subprocess.call(["modprobe", "vcan"], stderr=subprocess.DEVNULL)
  for i in range(3):
    if subprocess.call(["ip", "link", "add", f"vcan{i}", "type", "vcan"], stderr=subprocess.DEVNULL) != 0 \
            and not Path(f"/sys/class/net/vcan{i}").exists():
      return False
    subprocess.call(["ip", "link", "set", "up", f"vcan{i}"])
  return True


def ensure_vm_tools() -> list[str]:
  from tools.vcan_vm import vm
  missing = vm.problems()
  if missing and os.geteuid() == 0 and shutil.which("apt-get"):
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.call(["apt-get", "update", "-qq"], env=env)
    subprocess.call(["apt-get", "install", "-y", "-qq", "qemu-system-x86", "busybox-static"], env=env,
                    stdout=subprocess.DEVNULL)
    missing = vm.problems()
  return missing


def vcan_tests(args: list[str]) -> int:
  if native_vcan():
    print("run_all: this kernel has vcan: SocketCAN tests run natively", flush=True)
    return pytest([VCAN_TESTS, *args])
  sys.path.insert(0, str(REPO))
  missing = ensure_vm_tools()
  if missing:
    print(f"run_all: SKIPPED SocketCAN tests: no native vcan and no VM: {'; '.join(missing)}", flush=True)
    return 0
  from tools.vcan_vm import vm
  print("run_all: no vcan on this kernel: SocketCAN tests run inside the QEMU VM harness", flush=True)
  vm.build()
  cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "vcan", VCAN_TESTS, *args]
  rc = vm.run(cmd, timeout_s=900, cwd=REPO)
  return 1 if rc == 5 else rc


def main(argv: list[str]) -> int:
  only_vcan = "--vcan-only" in argv
  args = [a for a in argv if a != "--vcan-only"]
  if only_vcan:
    return vcan_tests([])
  if args:   # a filtered run (`make test ARGS=...`): as given, one process, no vcan
    return pytest(["-m", "not vcan", f"--ignore={VCAN_TESTS}", *args])
  workers = str(max(1, min(os.cpu_count() or 1, 4)))
  rc = pytest(["-m", "not vcan", "-n", workers, "--dist", "loadfile", *PARALLEL_DIRS])
  rc = pytest(["-m", "not vcan", *[f"--ignore={d}" for d in (*PARALLEL_DIRS, VCAN_TESTS)]]) or rc
  return vcan_tests([]) or rc


if __name__ == "__main__":
  raise SystemExit(main(sys.argv[1:]))
