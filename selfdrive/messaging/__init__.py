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
from collections.abc import Iterable, Mapping, Sequence

import capnp

from selfdrive.messaging.context import Context, InMemoryContext, Message, ZmqContext, default_context
from selfdrive.messaging.schema import CAN_FIELDS, EVENT_LAYOUT, log, log_from_bytes
from selfdrive.messaging.services import SERVICES, get_service

ALIVE_PERIODS = 10          # a service is dead after 10 expected periods without a message
FREQ_TOLERANCE = 0.2        # freq_ok: measured rate within +-20% of the table's rate

_MallocMessageBuilder = capnp._MallocMessageBuilder   # pycapnp's, as its new_message uses it
_LIST_SERVICES = frozenset(s for s in SERVICES if log.Event.schema.fields[s].proto.slot.type.which() == "list")

__all__ = [
  "log", "new_message", "new_event", "payload", "log_from_bytes", "can_list_to_can_capnp", "can_capnp_to_list",
  "CanEvent", "PubMaster", "SubMaster", "Context", "ZmqContext",
  "InMemoryContext", "Message", "SERVICES", "get_service",
]


def _new_event():
  # what log.Event.new_message() does (a MallocMessageBuilder, the same default first segment, so the
  # same bytes) without its keyword handling, which costs twice the allocation itself
  return _MallocMessageBuilder().init_root(log.Event)


def new_message(service: str | None = None, size: int | None = None, **kwargs):
  """A new Event builder; with `service`, its union member is initialised (lists need `size`)."""
  msg = log.Event.new_message(**kwargs) if kwargs else _new_event()   # valid defaults to true in the schema
  if service is not None:
    _init_payload(msg, service, size)
  return msg


def new_event(service: str, size: int | None = None):
  """(Event builder, its `service` member builder): new_message without reading the member back
  (`msg.carState` on a builder costs a failed attribute lookup inside pycapnp first)."""
  msg = _new_event()
  return msg, _init_payload(msg, service, size)


def payload(msg, service: str):
  """The `service` member of an Event (builder or reader), read by its schema field: `msg.carState` on
  a pycapnp object costs a failed attribute lookup first."""
  return msg._get_by_field(EVENT_LAYOUT[service][0])


def _init_payload(msg, service: str, size: int | None):
  if service not in SERVICES:
    get_service(service)   # raises, naming close matches
  if size is not None:
    return msg.init(service, size)
  return msg.init(service, 0) if service in _LIST_SERVICES else msg.init(service)


class CanEvent:
  """A can/sendcan Event builder with its frames beside it as tuples: the in-memory bus hands the tuples
  to subscribers (no per-frame capnp reads), the bytes are the builder's as always. Attribute reads and
  writes go to the builder (`msg.valid = False`, `msg.can`, `msg.to_bytes()`)."""
  __slots__ = ("builder", "frames")

  def __init__(self, builder, frames: list[tuple[int, bytes, int]]):
    object.__setattr__(self, "builder", builder)
    object.__setattr__(self, "frames", frames)

  def __getattr__(self, name: str):
    return getattr(self.builder, name)

  def __setattr__(self, name: str, value) -> None:
    setattr(self.builder, name, value)


def can_list_to_can_capnp(frames, msgtype: str = "can") -> CanEvent:
  """A `can` or `sendcan` Event holding frames (address, data, panda bus) (openpilot's name)."""
  # the tuples subscribers get must be the values as capnp stores them: an int address and bus, bytes
  if all(type(a) is int and type(d) is bytes and type(b) is int for a, d, b in frames):
    frames = list(frames)
  else:
    frames = [(int(a), bytes(d), int(b)) for a, d, b in frames]
  msg = new_message(msgtype, len(frames))
  lst = msg._get_by_field(EVENT_LAYOUT[msgtype][0])
  address, dat_field, src = CAN_FIELDS
  for i, (addr, dat, bus) in enumerate(frames):
    c = lst[i]
    c._set_by_field(address, addr)
    c._set_by_field(dat_field, dat)
    c._set_by_field(src, bus)
  return CanEvent(msg, frames)


def can_capnp_to_list(msg: Message, msgtype: str = "can") -> list[tuple[int, bytes, int]]:
  """The frames (address, data, bus) of a received can/sendcan Message, decoded once and shared by
  every consumer of that message (card and radard both read each `can`)."""
  return msg.frames(msgtype)


class PubMaster:
  """`name`: this publisher's name, for services several processes publish (processTiming)."""

  def __init__(self, services: Sequence[str], context: Context | None = None, name: str | None = None):
    self.context = context or default_context()
    self.sock = {s: self.context.publisher(get_service(s) and s, name) for s in services}

  def send(self, service: str, msg) -> None:
    """Publish a builder (stamped with the context's clock), a CanEvent, already-serialized bytes or a
    received Message (bytes and reader as they are: process replay's logged inputs)."""
    sock = self.sock.get(service)
    if sock is None:
      get_service(service)
      raise KeyError(f"PubMaster was not created with service {service!r} (has: {', '.join(self.sock)})")
    if isinstance(msg, bytes):
      sock.send(Message(msg))
      return
    if type(msg) is Message:
      sock.send(msg)
      return
    frames = None
    if type(msg) is CanEvent:
      frames, msg = msg.frames, msg.builder
    t = self.context.now_ns()
    msg.logMonoTime = t
    sock.send(Message(msg.to_bytes(), builder=msg, log_mono_time=t, frames=frames))


class _Checks(Mapping):
  """alive / freq_ok of every service as of the SubMaster's last update, computed when read: they
  depend only on the receive times and that update's time, so the loop does not pay for them."""

  def __init__(self, sm: SubMaster, check):
    self._sm, self._check = sm, check

  def __getitem__(self, service: str) -> bool:
    if service not in self._sm.updated:
      raise KeyError(service)
    return self._check(service)

  def __iter__(self):
    return iter(self._sm.services)

  def __len__(self) -> int:
    return len(self._sm.services)

  def __repr__(self) -> str:
    return repr(dict(self))


class SubMaster:
  """Latest message per service plus liveness, validity and frequency checks."""

  def __init__(self, services: Sequence[str], poll: Sequence[str] | None = None,
               ignore_alive: Iterable[str] = (), ignore_valid: Iterable[str] = (),
               context: Context | None = None):
    self.context = context or default_context()
    self.services = list(services)
    self.poll = list(poll) if poll is not None else None
    self.sock = {s: self.context.subscriber(get_service(s) and s) for s in self.services}
    self._socks = list(self.sock.items())
    self._wait_on = [self.sock[s] for s in (self.poll if self.poll is not None else self.services)]
    self.ignore_alive = set(ignore_alive)
    self.ignore_valid = set(ignore_valid)
    self.frame = -1
    self.updated = dict.fromkeys(self.services, False)
    self.recv_count = dict.fromkeys(self.services, 0)
    self.rcv_time = dict.fromkeys(self.services, 0.0)
    self.rcv_frame = dict.fromkeys(self.services, 0)
    self.alive: Mapping[str, bool] = _Checks(self, self._alive)
    self.freq_ok: Mapping[str, bool] = _Checks(self, self._freq_ok)
    self.valid = dict.fromkeys(self.services, True)
    self.logMonoTime = dict.fromkeys(self.services, 0)
    self.raw: dict[str, Message | None] = dict.fromkeys(self.services)
    self.msgs: dict[str, list[Message]] = {s: [] for s in self.services}  # every message of the last update
    self._recv_times: dict[str, list[float]] = {s: [] for s in self.services}
    self._check_time: float | None = None   # the last update's time: alive / freq_ok are as of then
    self._updated_last: list[str] = []        # the services the last update took messages of
    self._default = {s: Message(b"", new_message(s).as_reader()).view(s) for s in self.services}

  def __getitem__(self, service: str):
    """The latest message's payload (a read-only StructView, a tuple for list services)."""
    m = self.raw[service]
    return m.view(service) if m is not None else self._default[service]

  def update(self, timeout_ms: int = 100) -> None:
    """Wait up to timeout_ms for a message (on `poll` services, or any), then take all pending."""
    self.context.wait(self._wait_on, timeout_ms)
    self.update_msgs(self.context.now_ns() / 1e9, {s: r for s, sock in self._socks if (r := sock.recv_all())})

  def update_msgs(self, cur_time: float, msgs: dict[str, list[Message]]) -> None:
    """Take `msgs` (service -> what arrived since the last update; services without any may be left out)."""
    self.frame += 1
    self._check_time = cur_time
    updated, last_msgs = self.updated, self.msgs
    # only what the last update set is cleared: most services get nothing in most updates (lockstep
    # runs every step class every tick; plannerd's inputs change at 100 Hz, it runs at 20)
    for s in self._updated_last:
      last_msgs[s] = []
      updated[s] = False
    self._updated_last = now_updated = []
    for s, received in msgs.items():
      if not received or s not in updated:
        continue
      now_updated.append(s)
      last_msgs[s] = received
      updated[s] = True
      last = received[-1]
      self.raw[s] = last
      self.logMonoTime[s] = last.log_mono_time
      self.valid[s] = last.valid
      self.rcv_time[s] = cur_time
      self.rcv_frame[s] = self.frame
      n = len(received)
      self.recv_count[s] += n
      times = self._recv_times[s]
      times.extend([cur_time] * n)
      if len(times) > 256:
        del times[:-128]

  def _alive(self, s: str) -> bool:
    if self._check_time is None or self.recv_count[s] == 0:
      return False
    rate = SERVICES[s].rate_hz
    return rate <= 0 or (self._check_time - self.rcv_time[s]) < ALIVE_PERIODS / rate

  def _freq_ok(self, s: str) -> bool:
    rate = SERVICES[s].rate_hz
    if not self._alive(s):
      return False
    if rate <= 0:
      return True
    times = self._recv_times[s]
    first = bisect_left(times, self._check_time - max(1.0, 5.0 / rate))   # receive times are sorted
    n = len(times) - first
    if n < 2 or times[-1] <= times[first]:
      return False
    measured = (n - 1) / (times[-1] - times[first])
    return abs(measured / rate - 1.0) <= FREQ_TOLERANCE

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

