"""Loop timing for real-time daemons (openpilot's common/realtime.py)."""
from __future__ import annotations

import gc
import os
import time
from collections import deque

DT_CTRL = 0.01   # s, 100 Hz control clock
DT_PLAN = 0.05   # s, 20 Hz planner / radar clock

# SCHED_FIFO priorities of the real-time processes (openpilot's Priority: CTRL_HIGH 53 for card and
# controlsd, CTRL_LOW 51 for the 20 Hz planner and radar; pandad above them, the simulated car, whose
# clock every 10 ms batch follows, above all). Measured on the 2-core machine shared with other jobs (load
# 4-10): time.sleep(2 ms) overshoots p99 3.9 ms as SCHED_OTHER, 0.03 ms as SCHED_FIFO.
REALTIME_PRIORITY = {"simcar": 55, "pandad": 54, "card": 53, "controlsd": 53, "plannerd": 51, "radard": 51}
MIN_REALTIME_CPUS = 2   # fewer: the real-time loops stay SCHED_OTHER (config_realtime_process)
REALTIME_ENV = "LONGPILOT_REALTIME"   # "0": stay SCHED_OTHER (e.g. on a machine whose RT budget is taken)


def config_realtime_process(name: str) -> str:
  """Run this process SCHED_FIFO at its REALTIME_PRIORITY where the machine permits it (openpilot's
  config_realtime_process); what was allowed, for the log. Safe on any machine: refused, the process
  stays SCHED_OTHER (the kernel's RT throttling still leaves 5% of each second to the rest). Call it
  once the step is built but before the first socket: threads inherit the policy when they start (ZMQ's
  I/O thread, left SCHED_OTHER, delayed messages by 2-4 ms under load), and everything allocated so far
  is moved out of the cyclic GC's reach (gc.freeze), so a collection in the loop walks only what the
  loop made, not the modules and solvers."""
  gc.freeze()
  priority = REALTIME_PRIORITY.get(name)
  if priority is None:
    return "SCHED_OTHER (not a real-time process)"
  setting = os.environ.get(REALTIME_ENV, "1")
  if setting not in ("0", "1"):
    return f"SCHED_OTHER ({REALTIME_ENV}={setting!r}: expected 0 or 1)"
  if setting == "0":
    return f"SCHED_OTHER ({REALTIME_ENV}=0)"
  if len(os.sched_getaffinity(0)) < MIN_REALTIME_CPUS:
    # measured in the one-vCPU QEMU VM (tests/vcan): the six SCHED_FIFO loops leave the SCHED_OTHER processes
    # (the manager, loggerd, a slow start-up's imports) too little CPU and card never finished silencing the radar
    return f"SCHED_OTHER (one CPU: SCHED_FIFO needs at least {MIN_REALTIME_CPUS})"
  try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
  except (OSError, AttributeError) as e:   # EPERM without CAP_SYS_NICE / RLIMIT_RTPRIO; not Linux
    return f"SCHED_OTHER (SCHED_FIFO refused: {getattr(e, 'strerror', None) or e})"
  return f"SCHED_FIFO {priority}"


class Ratekeeper:
  """Keeps a loop at `rate` Hz; reports lag (how late this iteration started), remaining time
  before the next deadline and the period jitter (|measured period - nominal|) percentiles."""

  def __init__(self, rate: float, print_delay_threshold: float | None = None, clock=time.monotonic):
    self.interval = 1.0 / rate
    self.clock = clock
    self._next = clock() + self.interval
    self._last_start = None
    self.frame = 0
    self.remaining = 0.0
    self.lag = 0.0
    self.periods: deque[float] = deque(maxlen=1000)
    self.print_delay_threshold = print_delay_threshold

  def keep_time(self) -> bool:
    """Sleep until the next deadline; True when this iteration was late (lagged)."""
    self.remaining = self._next - self.clock()
    if self.remaining > 0:
      time.sleep(self.remaining)
    now = self.clock()
    self.lag = max(0.0, now - self._next)
    if self._last_start is not None:
      self.periods.append(now - self._last_start)
    self._last_start = now
    # A long stall resynchronises instead of bursting to catch up.
    self._next = max(self._next + self.interval, now) if self.lag < self.interval else now + self.interval
    self.frame += 1
    lagged = self.remaining < 0
    if lagged and self.print_delay_threshold is not None and -self.remaining > self.print_delay_threshold:
      print(f"lagging by {-self.remaining * 1000:.2f} ms")
    return lagged

  def mark(self, now: float | None = None) -> None:
    """For event-driven loops: record one iteration starting now (a period, no sleeping)."""
    now = self.clock() if now is None else now
    if self._last_start is not None:
      self.periods.append(now - self._last_start)
    self._last_start = now

  def jitter_ms(self) -> list[float]:
    return [abs(p - self.interval) * 1000.0 for p in self.periods]

  @property
  def period_ms(self) -> float:
    return (sum(self.periods) / len(self.periods) * 1000.0) if self.periods else self.interval * 1000.0


def timing_message(name: str, rk: Ratekeeper):
  """A processTiming Event: mean period, lag, jitter p50/p99 of `rk`'s recent iterations."""
  from selfdrive.messaging import new_message
  jit = sorted(rk.jitter_ms())
  msg = new_message("processTiming")
  pt = msg.processTiming
  pt.name, pt.periodMs, pt.lagMs = name, rk.period_ms, rk.lag * 1000.0
  if jit:
    pt.jitterMs, pt.jitterP50Ms = jit[int(0.99 * (len(jit) - 1))], jit[int(0.50 * (len(jit) - 1))]
  return msg
