"""The compiled capnp schema and (de)serialization helpers."""
from __future__ import annotations

from pathlib import Path

import capnp

from selfdrive.messaging.view import layout

capnp.remove_import_hook()
log = capnp.load(str(Path(__file__).with_name("log.capnp")))

NO_TRAVERSAL_LIMIT = 2**64 - 1
_ONE_SEGMENT = bytes(4)   # the segment table's first word: segment count - 1 = 0
# Schema field objects, for reads and writes without a lookup by name (selfdrive/messaging/view.py)
EVENT_LAYOUT = layout(log.Event.schema)   # service -> how to read its union member
LOG_MONO_TIME_FIELD, VALID_FIELD = (log.Event.schema.fields[f] for f in ("logMonoTime", "valid"))
CAN_FIELDS = tuple(log.CanData.schema.fields[f] for f in ("address", "dat", "src"))


def log_from_bytes(dat: bytes):
  """An Event reader over serialized bytes (the reader keeps the bytes alive)."""
  # A one-segment message (all of ours) is read from its segment directly: pycapnp's from_bytes is a
  # generator context manager, three times the cost of the read itself.
  if type(dat) is bytes and len(dat) >= 16 and dat[:4] == _ONE_SEGMENT and \
      int.from_bytes(dat[4:8], "little") * 8 + 8 == len(dat):
    return log.Event.from_segments([dat[8:]], traversal_limit_in_words=NO_TRAVERSAL_LIMIT)
  with log.Event.from_bytes(dat, traversal_limit_in_words=NO_TRAVERSAL_LIMIT) as msg:
    return msg
