"""Result files: strict JSON (never NaN or Infinity: a null with a reason) and atomic output folders.

Metrics builders put `None` where a value is undefined and say why in the object's `null_reasons`
(field -> one sentence). `dumps` is the last guard: a non-finite float that still slipped through
becomes null with the reason "non-finite value (nan)", and json.dumps runs with allow_nan=False.

`atomic_dir(out)` gives a fresh temporary folder beside `out`; when the block succeeds the folder is
renamed into place (replacing a previous run's output), when it fails it is deleted, so a failed run
never leaves files that claim success next to an old run's. A folder is only ever replaced if it is
empty or carries the marker file a previous run left (MARKER), never a user's other folder.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import numpy as np

MARKER = ".longpilot-output"
LEGACY_MARKERS = ("metrics.json", "config.json")   # sim outputs written before the marker existed


def number(record: dict, key: str, value, reason: str) -> None:
  """record[key] = value as a float if it is a finite number, else None with `reason`."""
  if value is not None and isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(float(value)):
    record[key] = float(value)
  else:
    record[key] = None
    record.setdefault("null_reasons", {})[key] = reason


def sanitize(obj):
  """A copy of obj with NumPy scalars made plain and every non-finite float replaced by None."""
  if isinstance(obj, dict):
    reasons = dict(obj.get("null_reasons") or {})
    out: dict = {}
    for k, v in obj.items():
      if k == "null_reasons":
        continue
      if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)):
        out[k] = None
        reasons.setdefault(k, f"non-finite value ({float(v)})")
      else:
        out[k] = sanitize(v)
    if reasons:
      out["null_reasons"] = reasons
    return out
  if isinstance(obj, (list, tuple)):
    return [None if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)) else sanitize(v) for v in obj]
  if isinstance(obj, np.bool_):
    return bool(obj)
  if isinstance(obj, np.integer):
    return int(obj)
  if isinstance(obj, np.floating):
    return float(obj)
  if isinstance(obj, Path):
    return str(obj)
  return obj


def dumps(obj, indent: int | None = 2) -> str:
  return json.dumps(sanitize(obj), indent=indent, allow_nan=False)


def write_json(path: Path, obj) -> None:
  Path(path).write_text(dumps(obj) + "\n")


def check_output_dir(out: Path, option: str = "--out") -> None:
  """ValueError (one line) unless `out` can take a run's output: missing, empty, or a previous run's."""
  out = Path(out)
  if not out.exists():
    if out.parent.exists() and not out.parent.is_dir():
      raise ValueError(f"{option} {out}: {out.parent} is not a directory")
    return
  if not out.is_dir():
    raise ValueError(f"{option} {out}: is a file; expected a directory (created if missing)")
  names = {p.name for p in out.iterdir()}
  if names and MARKER not in names and not all(m in names for m in LEGACY_MARKERS):
    raise ValueError(f"{option} {out}: exists and holds other files (no {MARKER} from an earlier run); "
                     "choose a new or empty directory")


@contextlib.contextmanager
def interrupt_on_sigterm() -> Iterator[None]:
  """Inside the block SIGTERM (a supervisor, `kill`) ends a command the way Ctrl-C does, so atomic_dir
  cleans up; the previous handler is back afterwards."""
  def handler(signum, frame):
    raise KeyboardInterrupt
  previous = signal.signal(signal.SIGTERM, handler)
  try:
    yield
  finally:
    signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def atomic_dir(out: Path, kind: str, option: str = "--out") -> Iterator[Path]:
  """A temporary folder that becomes `out` if the block succeeds (see the module docstring)."""
  out = Path(out)
  check_output_dir(out, option)
  try:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)   # mkdtemp makes it private; the output is an ordinary folder
  except OSError as e:
    raise ValueError(f"{option} {out}: cannot create it: {e.strerror or e}") from None
  try:
    yield tmp
    (tmp / MARKER).write_text(f"{kind}\n")
    if out.exists():
      old = out.with_name(f".{out.name}.old-{os.getpid()}")
      out.rename(old)
      tmp.rename(out)
      shutil.rmtree(old, ignore_errors=True)
    else:
      tmp.rename(out)
  except BaseException:
    shutil.rmtree(tmp, ignore_errors=True)
    raise


def one_line(e: BaseException) -> str:
  """An exception's message as one line (KeyError quotes its message; capnp appends a stack dump)."""
  text = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
  return str(text).strip().splitlines()[0] if str(text).strip() else type(e).__name__


T = TypeVar("T")


def run_in_atomic_dir(prog: str, out: Path, kind: str, work: Callable[[Path], T]) -> tuple[int, T | None]:
  """A command's output step: `work(folder)` inside atomic_dir(out, kind), SIGTERM ending it as Ctrl-C does.
  (0, what work returned), or, after one line on stderr naming `prog`, (2, None) for a ValueError (bad input),
  (1, None) for an OSError, (130, None) when interrupted; `out` is then left as it was."""
  try:
    with interrupt_on_sigterm(), atomic_dir(out, kind) as folder:
      return 0, work(folder)
  except (ValueError, OSError) as e:
    print(f"{prog}: {one_line(e)}", file=sys.stderr)
    return (2 if isinstance(e, ValueError) else 1), None
  except KeyboardInterrupt:
    print(f"{prog}: interrupted; {out} left as it was", file=sys.stderr)
    return 130, None
