"""Process replay (openpilot's practice): logged inputs -> the same step class -> compare outputs.

For one process (card, radard, plannerd, controlsd) the logged inputs are fed, sorted by
logMonoTime, through the in-memory bus into a fresh step class built from the log's CarParams.
Inputs with the same logMonoTime form one group (they were published in the same 10 ms tick); the
process's own logged outputs split a group where it ran (inputs logged after them came too late for that
run), and after each part that holds one of its triggers it runs once, as in the lockstep simulator.
Its outputs are compared, message by message and field by field, with the outputs stored in the log
(floats within 1e-7).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import groupby
from operator import itemgetter

from selfdrive.common.daemon import StepRunner
from selfdrive.manager.process_config import replayable
from selfdrive.messaging import InMemoryContext, Message, PubMaster, log_from_bytes
from selfdrive.messaging.schema import LOG_MONO_TIME_FIELD

TOLERANCE = 1e-7
MAX_DIFFS_SHOWN = 20


@dataclass(frozen=True)
class ProcessConfig:
  name: str
  make: Callable        # CarParams -> step instance
  inputs: tuple[str, ...]
  outputs: tuple[str, ...]


# carParams is published by card as a side output; it is compared only through the CarParams used.
NOT_COMPARED = {"carParams"}
# The replayable processes of the one process registry (selfdrive/manager/process_config.py).
CONFIGS = {p.name: ProcessConfig(p.name, p.make_step, p.subscribes,
                                 tuple(s for s in p.publishes if s not in NOT_COMPARED)) for p in replayable()}


@dataclass
class ReplayResult:
  process: str
  compared: int = 0
  diffs: list[str] = field(default_factory=list)
  count_mismatch: dict[str, tuple[int, int]] = field(default_factory=dict)

  @property
  def ok(self) -> bool:
    return not self.diffs and not self.count_mismatch

  def report(self) -> str:
    if self.ok:
      return f"{self.process}: OK ({self.compared} messages identical within {TOLERANCE:g})"
    lines = [f"{self.process}: FAILED ({len(self.diffs)} differing fields in {self.compared} messages compared)"]
    for svc, (logged, replayed) in self.count_mismatch.items():
      lines.append(f"  {svc}: {logged} messages in the log, {replayed} replayed")
    lines += [f"  {d}" for d in self.diffs[:MAX_DIFFS_SHOWN]]
    if len(self.diffs) > MAX_DIFFS_SHOWN:
      lines.append(f"  ... and {len(self.diffs) - MAX_DIFFS_SHOWN} more")
    return "\n".join(lines)


def _flatten(obj, prefix: str = "") -> dict:
  if isinstance(obj, dict):
    out = {}
    for k, v in obj.items():
      out.update(_flatten(v, f"{prefix}.{k}" if prefix else k))
    return out
  if isinstance(obj, list):
    out = {}
    for i, v in enumerate(obj):
      out.update(_flatten(v, f"{prefix}[{i}]"))
    return out
  return {prefix: obj}


def compare_events(logged, replayed, where: str) -> list[str]:
  """Field-by-field differences between two Events (floats within TOLERANCE)."""
  a, b = _flatten(logged.to_dict()), _flatten(replayed.to_dict())
  diffs = []
  for key in sorted(set(a) | set(b)):
    x, y = a.get(key), b.get(key)
    if isinstance(x, float) and isinstance(y, float):
      same = (math.isnan(x) and math.isnan(y)) or abs(x - y) <= TOLERANCE
    else:
      same = x == y
    if not same:
      diffs.append(f"{where}.{key}: logged {x!r}, replayed {y!r}")
  return diffs


class ReplayLog:
  """A log parsed once for process replay (every process checked on it shares the parse): `entries`,
  its Events as (logMonoTime ns, service, bytes, reader), sorted by logMonoTime (stable: ties keep
  their log order)."""

  def __init__(self, log: Iterable):
    entries = []
    for x in log:
      if isinstance(x, (bytes, bytearray)):
        data = bytes(x)
        e = log_from_bytes(data)
      else:
        data, e = x.as_builder().to_bytes(), x
      entries.append((e._get_by_field(LOG_MONO_TIME_FIELD), e._which_str(), data, e))
    entries.sort(key=itemgetter(0))
    self.entries: list[tuple[int, str, bytes, object]] = entries

  def car_params(self):
    for _, which, _, e in self.entries:
      if which == "carParams":
        return e.carParams
    raise ValueError("the log has no carParams event: cannot rebuild the process (is it a longpilot rlog?)")


def replay_process(cfg: ProcessConfig, log: Iterable | ReplayLog, CP=None, make=None) -> tuple[list, list]:
  """Run one process on the logged inputs: (replayed, logged) outputs in order, as (service, bytes, x)
  where x is the Event, or for replayed outputs the Message holding it (its reader is made only when
  asked for: identical bytes are never decoded)."""
  log = log if isinstance(log, ReplayLog) else ReplayLog(log)
  CP = CP if CP is not None else log.car_params()
  ctx = InMemoryContext()
  step = (make or cfg.make)(CP)
  runner = StepRunner(step, ctx, cfg.name)
  tap = ctx.tap()
  pm = PubMaster(list(cfg.inputs), context=ctx)
  inputs, outputs = set(cfg.inputs), set(cfg.outputs)
  logged = [(which, data, e) for _, which, data, e in log.entries if which in outputs]
  triggers = set(step.trigger or ())
  replayed = []

  def run(t_ns: int, segment: list) -> None:
    triggered = False
    for x_t, which, data, e in segment:
      # the logged message as is: its bytes, reader and logMonoTime (not stamped again, not parsed again)
      pm.send(which, Message(data, e, log_mono_time=x_t))
      triggered = triggered or which in triggers
    if triggered:
      runner.run_once(t_ns / 1e9)
      replayed.extend((svc, m.data, m) for svc, m in tap if svc in outputs)
      tap.clear()

  for t_ns, group in groupby(log.entries, key=itemgetter(0)):
    ctx.t_ns = t_ns
    # Inputs published after this process's own output in the same tick (e.g. controlsState, which
    # plannerd reads but controlsd publishes after it) reached it only on its next run: the log order
    # splits the tick into the process's runs.
    segment = []
    for x in group:
      if x[1] in outputs:
        run(t_ns, segment)
        segment = []
      elif x[1] in inputs:
        segment.append(x)
    run(t_ns, segment)
  return replayed, logged


def check_process(name: str, log: Iterable | ReplayLog, make=None) -> ReplayResult:
  """Replay `name` on a log (Events, raw bytes, or a ReplayLog to check several processes on one
  parse) and compare its outputs with the logged ones."""
  cfg = CONFIGS[name]
  replayed, logged = replay_process(cfg, log, make=make)
  res = ReplayResult(name)
  by_service: dict[str, tuple[list, list]] = {svc: ([], []) for svc in cfg.outputs}
  for i, outs in enumerate((logged, replayed)):
    for svc, data, e in outs:
      by_service[svc][i].append((data, e))
  for svc, (a, b) in by_service.items():
    if len(a) != len(b):
      res.count_mismatch[svc] = (len(a), len(b))
    for i, ((da, x), (db, y)) in enumerate(zip(a, b)):
      res.compared += 1
      if da != db:   # identical bytes are identical fields: only differences are walked
        y = y.event if isinstance(y, Message) else y
        res.diffs += compare_events(x, y, f"{svc}[{i}] t={x.logMonoTime / 1e9:.2f}s")
  return res
