"""Transports for messaging: ZMQ PUB/SUB between processes, an in-memory bus inside one.

A context owns the clock that stamps logMonoTime and drives SubMaster's alive/freq checks:
wall-clock monotonic for ZMQ, a clock you set for the in-memory bus (lockstep sim, replay).
"""
from __future__ import annotations

import os
import time
from abc import ABC, abstractmethod
from collections import deque
from pathlib import Path

import zmq

from selfdrive.messaging.schema import CAN_FIELDS, EVENT_LAYOUT, LOG_MONO_TIME_FIELD, VALID_FIELD, log_from_bytes
from selfdrive.messaging.services import get_service
from selfdrive.messaging.view import event_field_view

_ADDRESS, _DAT, _SRC = CAN_FIELDS


class Message:
  """One received message: its bytes, its Event reader (parsed on first use) and, on the in-memory bus,
  what the publisher already knew: the builder (read without parsing the bytes), logMonoTime and the
  CAN frames as tuples. The view of its payload (selfdrive/messaging/view.py) is made once and shared
  by every subscriber, so each field is read from capnp at most once per message."""
  __slots__ = ("data", "_event", "_builder", "_log_mono_time", "_valid", "_frames", "_view")

  def __init__(self, data: bytes, event=None, builder=None, log_mono_time: int | None = None, frames=None):
    self.data = data
    self._event = event
    self._builder = builder
    self._log_mono_time = log_mono_time
    self._valid: bool | None = None
    self._frames = frames   # can/sendcan: [(address, dat, src)], decoded once for every consumer
    self._view = None

  @property
  def event(self):
    if self._event is None:
      self._event = self._builder.as_reader() if self._builder is not None else log_from_bytes(self.data)
    return self._event

  @property
  def log_mono_time(self) -> int:
    if self._log_mono_time is None:
      self._log_mono_time = self.event._get_by_field(LOG_MONO_TIME_FIELD)
    return self._log_mono_time

  @property
  def valid(self) -> bool:
    if self._valid is None:
      self._valid = self.event._get_by_field(VALID_FIELD)
    return self._valid

  def view(self, service: str):
    """The payload (the Event's `service` member) as a StructView, or a tuple for list services."""
    if self._view is None:
      self._view = event_field_view(self.event, *EVENT_LAYOUT[service])
    return self._view

  def frames(self, service: str) -> list[tuple[int, bytes, int]]:
    """The (address, dat, src) frames of a can/sendcan message."""
    if self._frames is None:
      lst = self.event._get_by_field(EVENT_LAYOUT[service][0])
      self._frames = [(c._get_by_field(_ADDRESS), c._get_by_field(_DAT), c._get_by_field(_SRC)) for c in lst]
    return self._frames


class Publisher(ABC):
  @abstractmethod
  def send(self, msg: Message) -> None: ...

  def close(self) -> None:
    pass


class Subscriber(ABC):
  @abstractmethod
  def recv_all(self) -> list[Message]: ...

  def close(self) -> None:
    pass


class Context(ABC):
  @abstractmethod
  def now_ns(self) -> int: ...

  @abstractmethod
  def publisher(self, service: str, name: str | None = None) -> Publisher: ...

  @abstractmethod
  def subscriber(self, service: str) -> Subscriber: ...

  @abstractmethod
  def wait(self, subs: list[Subscriber], timeout_ms: int) -> None:
    """Block until one of `subs` has a message or timeout_ms passes."""


# ---------------------------------------------------------------- ZMQ

def ipc_dir() -> Path:
  """Where ipc sockets live; LONGPILOT_PREFIX keeps concurrent stacks (tests, benches) apart."""
  root = Path(os.environ.get("LONGPILOT_IPC_DIR", "/tmp/longpilot_ipc"))
  return root / os.environ.get("LONGPILOT_PREFIX", "default")


def service_address(service: str, publisher: str | None = None) -> str:
  """ipc://<ipc_dir>/<service>[.<publisher>] by default; LONGPILOT_MSG_TRANSPORT=tcp uses
  127.0.0.1:<port> (single-publisher services only)."""
  if os.environ.get("LONGPILOT_MSG_TRANSPORT", "ipc") == "tcp" and publisher is None:
    port = get_service(service).port + int(os.environ.get("LONGPILOT_PORT_OFFSET", "0"))
    return f"tcp://127.0.0.1:{port}"
  d = ipc_dir()
  d.mkdir(parents=True, exist_ok=True)
  return f"ipc://{d / service}" + (f".{publisher}" if publisher else "")


class _ZmqPublisher(Publisher):
  def __init__(self, ctx: zmq.Context, service: str, name: str | None = None):
    publishers = get_service(service).publishers
    if publishers and name not in publishers:
      raise ValueError(f"service {service!r} has named publishers {publishers}: publish it as one of them")
    self.sock = ctx.socket(zmq.PUB)
    self.sock.setsockopt(zmq.SNDHWM, 1000)
    self.sock.setsockopt(zmq.LINGER, 0)
    self.sock.bind(service_address(service, name if publishers else None))

  def send(self, msg: Message) -> None:
    self.sock.send(msg.data, copy=False)

  def close(self) -> None:
    self.sock.close()


class _ZmqSubscriber(Subscriber):
  def __init__(self, ctx: zmq.Context, service: str):
    self.sock = ctx.socket(zmq.SUB)
    self.sock.setsockopt(zmq.RCVHWM, 1000)
    self.sock.setsockopt(zmq.LINGER, 0)
    self.sock.setsockopt(zmq.SUBSCRIBE, b"")
    for name in get_service(service).publishers or (None,):
      self.sock.connect(service_address(service, name))

  def recv_all(self) -> list[Message]:
    out = []
    while True:
      try:
        out.append(Message(self.sock.recv(zmq.NOBLOCK)))
      except zmq.Again:
        return out

  def close(self) -> None:
    self.sock.close()


class ZmqContext(Context):
  def __init__(self):
    self.zmq = zmq.Context.instance()

  def now_ns(self) -> int:
    return time.monotonic_ns()

  def publisher(self, service: str, name: str | None = None) -> Publisher:
    return _ZmqPublisher(self.zmq, service, name)

  def subscriber(self, service: str) -> Subscriber:
    return _ZmqSubscriber(self.zmq, service)

  def wait(self, subs: list[Subscriber], timeout_ms: int) -> None:
    if timeout_ms <= 0 or not subs:
      return
    poller = zmq.Poller()
    for s in subs:
      poller.register(s.sock, zmq.POLLIN)
    poller.poll(timeout_ms)


# ---------------------------------------------------------------- in-memory

class _MemSubscriber(Subscriber):
  def __init__(self, bus: InMemoryContext, service: str):
    self.bus, self.service = bus, service
    self.queue: list[Message] = []

  def recv_all(self) -> list[Message]:
    out, self.queue = self.queue, []
    return out

  def close(self) -> None:
    self.bus._subs[self.service].remove(self)


class _MemPublisher(Publisher):
  def __init__(self, bus: InMemoryContext, service: str):
    self.bus, self.service = bus, service
    self.subs = bus._subs[service]

  def send(self, msg: Message) -> None:
    # One Message per publish, shared by every subscriber and the taps: consumers see exactly the
    # logged bytes (read through the builder that made them, or parsed once).
    for sub in self.subs:
      sub.queue.append(msg)
    for tap in self.bus._taps:
      tap.append((self.service, msg))


class InMemoryContext(Context):
  """A deterministic bus inside one process, with a clock the caller advances."""

  def __init__(self, t_ns: int = 0):
    self.t_ns = t_ns
    self._subs: dict[str, list[_MemSubscriber]] = {}
    self._taps: list[deque] = []

  def now_ns(self) -> int:
    return self.t_ns

  def set_time(self, t_s: float) -> None:
    self.t_ns = int(round(t_s * 1e9))

  def publisher(self, service: str, name: str | None = None) -> Publisher:
    self._subs.setdefault(service, [])
    return _MemPublisher(self, service)

  def subscriber(self, service: str) -> Subscriber:
    sub = _MemSubscriber(self, service)
    self._subs.setdefault(service, []).append(sub)
    return sub

  def wait(self, subs: list[Subscriber], timeout_ms: int) -> None:
    # Nothing can arrive while we wait: the caller drives every publisher in this process.
    return

  def tap(self) -> deque:
    """Every message of every service, in publish order, as (service, Message): the logger's view."""
    q: deque = deque()
    self._taps.append(q)
    return q


_default: Context | None = None


def default_context() -> Context:
  """The process-wide ZMQ context (created on first use)."""
  global _default
  if _default is None:
    _default = ZmqContext()
  return _default
