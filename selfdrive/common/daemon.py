"""Binds a pure step class to messaging: the same step runs as a daemon, in lockstep, in replay.

A step class declares what it reads and writes and does no I/O:

    class Plannerd:
      subscribes = ("carState", "radarState")
      publishes = ("longitudinalPlan",)
      trigger = ("radarState",)   # run when one of these arrives; None: run at rate_hz
      rate_hz = 20.0
      def step(self, sm, t: float) -> list[tuple[str, capnp builder]]: ...
"""
from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from typing import Protocol

from selfdrive.common.realtime import Ratekeeper, config_realtime_process, timing_message
from selfdrive.messaging import Context, PubMaster, SubMaster


class Step(Protocol):
  subscribes: Sequence[str]
  publishes: Sequence[str]
  trigger: Sequence[str] | None
  rate_hz: float

  def step(self, sm: SubMaster, t: float) -> list[tuple[str, object]]: ...


class StepRunner:
  """One step class bound to a SubMaster/PubMaster on a context."""

  def __init__(self, step: Step, context: Context | None = None, name: str | None = None):
    self.step = step
    self.name = name or type(step).__name__.lower()
    self.sm = SubMaster(step.subscribes, poll=step.trigger, context=context)
    self.pm = PubMaster(step.publishes, context=context)
    self.context = self.sm.context
    self._trigger = tuple(step.trigger) if step.trigger is not None else None

  def triggered(self) -> bool:
    if self._trigger is None:
      return True
    updated = self.sm.updated
    for s in self._trigger:
      if updated[s]:
        return True
    return False

  def run_once(self, t: float, timeout_ms: int = 0) -> list[str]:
    """Take pending messages; run the step if it is due. The services it published."""
    self.sm.update(timeout_ms)
    if not self.triggered():
      return []
    sent = []
    send = self.pm.send
    for service, msg in self.step.step(self.sm, t):
      send(service, msg)
      sent.append(service)
    return sent


class StopFlag:
  """Set by SIGINT/SIGTERM, so a loop ends cleanly (files closed, sockets shut, no traceback)."""

  def __init__(self):
    self.requested = False
    signal.signal(signal.SIGINT, self)
    signal.signal(signal.SIGTERM, self)

  def __call__(self, signum, frame):
    self.requested = True


def run_daemon(step: Step, context: Context | None = None, name: str | None = None) -> int:
  """Run `step` in real time until SIGINT/SIGTERM; reports its timing on processTiming at 1 Hz."""
  stop = StopFlag()
  name = name or type(step).__name__.lower()
  # before any socket: ZMQ's I/O thread, which moves every message, inherits the policy when it starts
  print(f"{name}: {config_realtime_process(name)}", file=sys.stderr)
  runner = StepRunner(step, context, name)
  timing = PubMaster(["processTiming"], context=runner.context, name=runner.name)
  rk = Ratekeeper(step.rate_hz)
  last_report = 0.0
  clock = runner.context.now_ns
  primary = step.publishes[0]
  while not stop.requested:
    if step.trigger is None:
      runner.run_once(clock() / 1e9)
      rk.keep_time()
    elif primary in runner.run_once(clock() / 1e9, timeout_ms=100):
      rk.mark()   # event-driven: the period is the time between publications of the primary output
    t = clock() / 1e9
    if t - last_report >= 1.0:
      last_report = t
      timing.send("processTiming", timing_message(runner.name, rk))
  sys.stdout.flush()
  return 0
