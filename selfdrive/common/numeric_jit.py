"""numba implementations of the numeric.py helpers, so that the control core's pure functions compile unchanged.

Importing this module registers an overload for each helper: inside a numba.njit function, `where(c, a, b)`,
`clip`, `interp`, ... resolve to the element-wise code below, so `njit(v_pid_linear)` (and every other pure
function written with the helpers) compiles from its one source. The overloads compute what NumPy computes for
one element of an array, NaN included (np.maximum / np.clip / np.interp / np.sign propagate NaN): the batch
engine's kernel (tools/sim/batch/kernel.py) replaces its NumPy arrays with them, so they must give its numbers,
bit for bit. Only the batch engine imports this (numba's import costs ~0.5 s; the daemons never pay it).

Compile with `jit` below: error_model="numpy" (a float division by zero is inf/nan, as in NumPy, not
ZeroDivisionError), no fastmath (IEEE arithmetic in source order: the same bits as NumPy), cache=True.
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import inspect
import math
import sys

try:
  import numba
  from numba.core.caching import CacheImpl, InTreeCacheLocator
  from numba.extending import overload, register_jitable
except ImportError as e:   # a clear error, never a silent slow path
  raise ImportError("the batch engine's compiled kernel needs numba (pinned in requirements.txt): "
                    "run `make setup` or `pip install -r requirements.txt`") from e
import numpy as np

from selfdrive.common import numeric

# numba's own thread pool for prange, not GNU OpenMP: a process that ran a kernel on OpenMP cannot fork (OpenMP
# terminates it), and the sweep runner forks workers after running chunks in process.
numba.config.THREADING_LAYER = "workqueue"


def jit(fn=None, **kwargs):
  """numba.njit with the options every kernel of the batch engine needs (see the module doc)."""
  options = {"cache": True, "error_model": "numpy", "nogil": True, **kwargs}
  return numba.njit(**options)(fn) if fn is not None else numba.njit(**options)


@overload(numeric.where)
def _where(cond, a, b):
  def impl(cond, a, b):
    return a if cond else b
  return impl


@overload(numeric.maximum)
def _maximum(a, b):
  def impl(a, b):   # np.maximum: NaN if either is NaN
    return a if (a >= b or a != a) else b
  return impl


@overload(numeric.minimum)
def _minimum(a, b):
  def impl(a, b):   # np.minimum: NaN if either is NaN
    return a if (a <= b or a != a) else b
  return impl


@overload(numeric.clip)
def _clip(x, lo, hi):
  def impl(x, lo, hi):   # np.clip = minimum(maximum(x, lo), hi)
    y = x if (x >= lo or x != x) else lo
    return y if (y <= hi or y != y) else hi
  return impl


@overload(numeric.logical_not)
def _logical_not(c):
  def impl(c):
    return not c
  return impl


@overload(numeric.sign)
def _sign(x):
  def impl(x):   # np.sign: NaN stays NaN
    if x != x:
      return x
    return float((x > 0) - (x < 0))
  return impl


@overload(numeric.sqrt)
def _sqrt(x):
  def impl(x):
    return math.sqrt(x) if x >= 0 else math.nan   # np.sqrt of a negative: nan, no exception
  return impl


@overload(numeric.isnan)
def _isnan(x):
  def impl(x):
    return math.isnan(x)
  return impl


@overload(numeric.isfinite)
def _isfinite(x):
  def impl(x):
    return math.isfinite(x)
  return impl


@overload(numeric.f32)
def _f32(x):
  def impl(x):
    return np.float64(np.float32(x))
  return impl


@overload(numeric.interp)
def _interp(x, xp, fp):
  """np.interp for one x over one table (a 1-D array or a homogeneous tuple): fp[0] at or below xp[0], fp[-1] at
  or beyond xp[-1], else slope * (x - xp[i-1]) + fp[i-1] on the first segment with x < xp[i] (NumPy's arithmetic;
  at an interior breakpoint the slope term is 0 and fp[i-1] is exact, as NumPy returns it)."""
  def impl(x, xp, fp):
    if x != x:
      return x
    if x <= xp[0]:
      return float(fp[0])
    n = len(xp)
    for i in range(1, n):
      if x < xp[i]:
        slope = (fp[i] - fp[i - 1]) / (xp[i] - xp[i - 1])
        return float(slope * (x - xp[i - 1]) + fp[i - 1])
    return float(fp[n - 1])
  return impl


# --- compiling a tree of pure functions ------------------------------------------------------------------------
OUR_PACKAGES = ("selfdrive.", "opendbc.", "tools.")
_registered: set = set()


def _tree(fn, seen: set) -> None:
  """fn and every function of our packages it calls by a global name (or kernel it calls), recursively."""
  for name in fn.__code__.co_names:
    g = fn.__globals__.get(name)
    g = getattr(g, "py_func", g)   # another kernel: its Python function
    if inspect.isfunction(g) and g.__module__.startswith(OUR_PACKAGES) and g not in seen and g not in _helpers:
      seen.add(g)
      _tree(g, seen)


def _sources(fns: set) -> list[str]:
  """The files the compiled code depends on: every function's module and the modules it imports from (where the
  constants numba freezes into the code live)."""
  files = {inspect.getsourcefile(sys.modules[__name__])}
  for g in fns:
    path = inspect.getsourcefile(g)
    files.add(path)
    for node in ast.walk(ast.parse(open(path).read())):
      if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and \
          node.module.startswith(tuple(p[:-1] for p in OUR_PACKAGES)):
        spec = importlib.util.find_spec(node.module)
        if spec is not None and spec.origin and spec.origin.endswith(".py"):
          files.add(spec.origin)
  return sorted(files)


def kernel(fn=None, **options):
  """Decorator: numba.njit(cache=True, error_model="numpy", ...) of a kernel, after registering every pure function
  it calls (and they call) as compilable (register_jitable): the control core compiles from its one source.
  A kernel calls only kernels defined above it (so that its tree is known here). Pass gain tables to the pure
  functions as tuples, not arrays: a call with an array costs two atomic reference counts per array (numba's
  IR-level inlining, which would avoid them, gave wrong numbers here: not used).

  numba's cache checks only the kernel's own file; here the cache is stamped with the content of every file the
  tree's code comes from (and numba's / NumPy's versions), so editing longcontrol.py recompiles rather than running
  a stale kernel."""
  def wrap(fn):
    seen: set = {fn}
    _tree(fn, seen)
    for g in seen - {fn}:
      if g not in _registered:
        register_jitable(error_model="numpy")(g)
        _registered.add(g)
    h = hashlib.sha256(f"numba {numba.__version__} numpy {np.__version__}".encode())
    for path in _sources(seen):
      h.update(path.encode() + b"\0" + open(path, "rb").read())
    _stamps[(inspect.getsourcefile(fn), fn.__code__.co_firstlineno)] = h.hexdigest()
    return jit(fn, **options)
  return wrap(fn) if fn is not None else wrap


_stamps: dict[tuple[str, int], str] = {}


class _TreeLocator(InTreeCacheLocator):
  """The in-tree cache (__pycache__ next to the kernel's file), stamped by its tree's sources (kernel())."""

  @classmethod
  def from_function(cls, py_func, py_file):
    if (py_file, py_func.__code__.co_firstlineno) not in _stamps:
      return None
    self = super().from_function(py_func, py_file)
    if self is not None:
      self._key = (py_file, py_func.__code__.co_firstlineno)
    return self

  def get_source_stamp(self):
    return _stamps[self._key]


CacheImpl._locator_classes.insert(0, _TreeLocator)
_helpers = {numeric.where, numeric.maximum, numeric.minimum, numeric.clip, numeric.logical_not, numeric.sign,
            numeric.sqrt, numeric.isnan, numeric.isfinite, numeric.f32, numeric.interp}
