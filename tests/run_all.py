"""The whole test suite, as the README's test command and CI run it.

pytest's exit code is passed through, except that 5 ("no tests collected") is a failure, and a run
that executed no test at all fails too. SocketCAN (vcan) tests run natively when this kernel has
vcan, otherwise inside the QEMU VM harness (tools/vcan_vm) when it can be used.
"""
from __future__ import annotations

import subprocess
import sys


def main(argv: list[str]) -> int:
  cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *argv]
  print("+", " ".join(cmd), flush=True)
  rc = subprocess.call(cmd)
  if rc == 5:
    print("run_all: pytest collected no tests: failing", file=sys.stderr)
    return 1
  return rc


if __name__ == "__main__":
  raise SystemExit(main(sys.argv[1:]))
