"""The compiled capnp schema and (de)serialization helpers."""
from __future__ import annotations

from pathlib import Path

import capnp

capnp.remove_import_hook()
log = capnp.load(str(Path(__file__).with_name("log.capnp")))

NO_TRAVERSAL_LIMIT = 2**64 - 1


def log_from_bytes(dat: bytes):
  """An Event reader over serialized bytes (the reader keeps the bytes alive)."""
  with log.Event.from_bytes(dat, traversal_limit_in_words=NO_TRAVERSAL_LIMIT) as msg:
    return msg
