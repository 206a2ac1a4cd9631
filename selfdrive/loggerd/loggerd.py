"""loggerd: subscribes to every logged service and writes the route as crash-safe rlog segments."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from selfdrive.common.daemon import StopFlag
from selfdrive.loggerd.logwriter import FLUSH_INTERVAL_S, RouteWriter
from selfdrive.messaging import Context, ZmqContext
from selfdrive.messaging.services import SERVICES


def logged_services() -> list[str]:
  return [name for name, s in SERVICES.items() if s.logged]


def run_loggerd(root: Path, route: str | None = None, context: Context | None = None,
                services: list[str] | None = None) -> int:
  ctx = context or ZmqContext()
  subs = {s: ctx.subscriber(s) for s in (services or logged_services())}
  writer = RouteWriter(root, route)
  stop = StopFlag()
  print(f"loggerd: writing {root / writer.route}--<n>/rlog.zst", flush=True)
  last_flush = time.monotonic()
  while not stop.requested:
    ctx.wait(list(subs.values()), 50)
    now_ns = ctx.now_ns()
    for sub in subs.values():
      for msg in sub.recv_all():
        writer.write(msg.data, now_ns)
    if time.monotonic() - last_flush >= FLUSH_INTERVAL_S:
      writer.flush()
      last_flush = time.monotonic()
  writer.close()
  return 0


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="loggerd", description=__doc__)
  p.add_argument("--root", type=Path, default=Path("out/realdata"), help="where route segments go")
  p.add_argument("--route", default=None, help="route name (default: wall-clock time)")
  a = p.parse_args(argv)
  return run_loggerd(a.root, a.route)


if __name__ == "__main__":
  raise SystemExit(main())
