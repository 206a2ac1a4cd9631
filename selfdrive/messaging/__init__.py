"""openpilot-style messaging: capnp Events over a pluggable transport.

    pm = PubMaster(['carState'])                       # ZMQ (real processes)
    sm = SubMaster(['carState', 'radarState'])
    pm.send('carState', new_message('carState'))
    sm.update(100); sm['carState'].vEgo, sm.updated, sm.alive, sm.valid, sm.freq_ok

The transport is an explicit `context`: `ZmqContext()` (default, ipc or loopback tcp) or
`InMemoryContext()` (one process, a clock you drive: the lockstep simulator and process replay).
"""
from __future__ import annotations

from bisect import bisect_left
from collections.abc import Iterable, Sequence
from functools import cache

from selfdrive.messaging.context import Context, InMemoryContext, Message, ZmqContext, default_context
from selfdrive.messaging.schema import log, log_from_bytes
from selfdrive.messaging.services import SERVICES, get_service

ALIVE_PERIODS = 10          # a service is dead after 10 expected periods without a message
FREQ_TOLERANCE = 0.2        # freq_ok: measured rate within +-20% of the table's rate

__all__ = [
  "log", "new_message", "log_from_bytes", "can_list_to_can_capnp", "can_capnp_to_list",
  "PubMaster", "SubMaster", "Context", "ZmqContext",
  "InMemoryContext", "Message", "SERVICES", "get_service",
]


def new_message(service: str | None = None, size: int | None = None, **kwargs):
  """A new Event builder; with `service`, its union member is initialised (lists need `size`)."""
  msg = log.Event.new_message(valid=True, **kwargs)
  if service is not None:
    get_service(service)
    if size is None and _is_list(service):
      size = 0
    if size is None:
      msg.init(service)
    else:
      msg.init(service, size)
  return msg


def can_list_to_can_capnp(frames, msgtype: str = "can"):
  """A `can` or `sendcan` Event holding frames (address, data, panda bus) (openpilot's name)."""
  msg = new_message(msgtype, len(frames))
  for c, (addr, dat, bus) in zip(getattr(msg, msgtype), frames):
    c.address, c.dat, c.src = addr, dat, bus
  return msg


def can_capnp_to_list(msg: Message, msgtype: str = "can") -> list[tuple[int, bytes, int]]:
  """The frames (address, data, bus) of a received can/sendcan Message, decoded once and shared by
  every consumer of that message (card and radard both read each `can`)."""
  if msg.frames_cache is None:
    msg.frames_cache = [(c._get("address"), c._get("dat"), c._get("src")) for c in getattr(msg.event, msgtype)]
  return msg.frames_cache


@cache
def _is_list(service: str) -> bool:
  return log.Event.schema.fields[service].proto.slot.type.which() == "list"


class PubMaster:
  """`name`: this publisher's name, for services several processes publish (processTiming)."""

  def __init__(self, services: Sequence[str], context: Context | None = None, name: str | None = None):
    self.context = context or default_context()
    self.sock = {s: self.context.publisher(get_service(s) and s, name) for s in services}

  def send(self, service: str, msg) -> None:
    """Publish a builder (stamped with the context's clock) or already-serialized bytes."""
    if service not in self.sock:
      get_service(service)
      raise KeyError(f"PubMaster was not created with service {service!r} (has: {', '.join(self.sock)})")
    if isinstance(msg, bytes):
      self.sock[service].send(msg, None)
      return
    msg.logMonoTime = self.context.now_ns()
    self.sock[service].send(msg.to_bytes(), msg)


class SubMaster:
  """Latest message per service plus liveness, validity and frequency checks."""

  def __init__(self, services: Sequence[str], poll: Sequence[str] | None = None,
               ignore_alive: Iterable[str] = (), ignore_valid: Iterable[str] = (),
               context: Context | None = None):
    self.context = context or default_context()
    self.services = list(services)
    self.poll = list(poll) if poll is not None else None
    self.sock = {s: self.context.subscriber(get_service(s) and s) for s in self.services}
    self.ignore_alive = set(ignore_alive)
    self.ignore_valid = set(ignore_valid)
    self.frame = -1
    self.updated = dict.fromkeys(self.services, False)
    self.recv_count = dict.fromkeys(self.services, 0)
    self.rcv_time = dict.fromkeys(self.services, 0.0)
    self.rcv_frame = dict.fromkeys(self.services, 0)
    self.alive = dict.fromkeys(self.services, False)
    self.freq_ok = dict.fromkeys(self.services, False)
    self.valid = dict.fromkeys(self.services, True)
    self.logMonoTime = dict.fromkeys(self.services, 0)
    self.raw: dict[str, Message | None] = dict.fromkeys(self.services)
    self.msgs: dict[str, list[Message]] = {s: [] for s in self.services}  # every message of the last update
    self._recv_times: dict[str, list[float]] = {s: [] for s in self.services}
    self.data = {s: getattr(new_message(s).as_reader(), s) for s in self.services}

  def __getitem__(self, service: str):
    return self.data[service]

  def update(self, timeout_ms: int = 100) -> None:
    """Wait up to timeout_ms for a message (on `poll` services, or any), then take all pending."""
    wait_on = [self.sock[s] for s in (self.poll if self.poll is not None else self.services)]
    self.context.wait(wait_on, timeout_ms)
    self.update_msgs(self.context.now_ns() / 1e9, {s: sock.recv_all() for s, sock in self.sock.items()})

  def update_msgs(self, cur_time: float, msgs: dict[str, list[Message]]) -> None:
    self.frame += 1
    for s in self.services:
      received = msgs.get(s) or []
      self.msgs[s] = received
      self.updated[s] = bool(received)
      if received:
        last = received[-1]
        self.raw[s] = last
        event = last.event
        self.data[s] = getattr(event, s)
        self.logMonoTime[s] = event.logMonoTime
        self.valid[s] = event.valid
        self.rcv_time[s] = cur_time
        self.rcv_frame[s] = self.frame
        self.recv_count[s] += len(received)
        times = self._recv_times[s]
        times.extend([cur_time] * len(received))
        if len(times) > 256:
          del times[:-128]
      self._update_checks(s, cur_time)

  def _update_checks(self, s: str, cur_time: float) -> None:
    rate = SERVICES[s].rate_hz
    seen = self.recv_count[s] > 0
    if rate <= 0:
      self.alive[s] = seen
      self.freq_ok[s] = seen
      return
    self.alive[s] = seen and (cur_time - self.rcv_time[s]) < ALIVE_PERIODS / rate
    if not self.alive[s]:
      self.freq_ok[s] = False
      return
    times = self._recv_times[s]
    first = bisect_left(times, cur_time - max(1.0, 5.0 / rate))   # receive times are sorted
    n = len(times) - first
    if n < 2 or times[-1] <= times[first]:
      self.freq_ok[s] = False
      return
    measured = (n - 1) / (times[-1] - times[first])
    self.freq_ok[s] = abs(measured / rate - 1.0) <= FREQ_TOLERANCE

  def all_alive(self, services: Iterable[str] | None = None) -> bool:
    return all(self.alive[s] for s in (services or self.services) if s not in self.ignore_alive)

  def all_valid(self, services: Iterable[str] | None = None) -> bool:
    return all(self.valid[s] for s in (services or self.services) if s not in self.ignore_valid)

  def all_freq_ok(self, services: Iterable[str] | None = None) -> bool:
    return all(self.freq_ok[s] for s in (services or self.services) if s not in self.ignore_alive)

  def all_checks(self, services: Iterable[str] | None = None) -> bool:
    return self.all_alive(services) and self.all_valid(services) and self.all_freq_ok(services)

  def close(self) -> None:
    for sock in self.sock.values():
      sock.close()

