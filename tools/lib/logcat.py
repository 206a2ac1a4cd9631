"""Print the events of an rlog file, segment or route (one line each, or one service in full)."""
from __future__ import annotations

import argparse
import warnings

from tools.lib.logreader import LogReader, LogWarning


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="longpilot logcat", description=__doc__)
  p.add_argument("path", help="rlog.zst file, segment directory or route")
  p.add_argument("--service", "-s", default=None, help="only this service, printed in full")
  p.add_argument("--limit", "-n", type=int, default=0, help="stop after N events (0: all)")
  a = p.parse_args(argv)
  shown = 0
  with warnings.catch_warnings():
    warnings.simplefilter("always", LogWarning)
    for ev in LogReader(a.path):
      which = ev.which()
      if a.service and which != a.service:
        continue
      if a.service:
        print(ev)
      else:
        print(f"{ev.logMonoTime / 1e9:12.3f}  {which}")
      shown += 1
      if a.limit and shown >= a.limit:
        break
  return 0
