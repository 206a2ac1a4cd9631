"""CarParams construction shared by car ports: defaults, then the port's values, then overrides, then
validation, so a bad value is one clear error when CarParams is built, never an IndexError or a NaN
inside a control loop."""
from __future__ import annotations

import difflib
import math

from selfdrive.messaging import log

# The authors' code as they ran it (REFERENCE §7): the fork's linear planner, the 10 s MPC grid with
# TR = 1.3 s (their MPC branch; openpilot's 1.8 stays one --param away) and one real-time iteration per
# MPC call (ACADO's RTI; on the paper's oscillation it moves max |dv| of every follower by <= 0.008 m/s
# against the converged solve, at 1/2.6 of its cost: README "Planners").
PLANNER_DEFAULTS = {
  "jamDistance": 4.0, "linearTimeHeadway": 1.7, "linearKBP": [0.0, 40.0], "linearKV": [0.40, 0.10],
  "linearPBP": [0.0, 40.0], "linearPV": [1.0, 0.25], "linearVariant": "fork",
  "maxRunawaySpeed": 2.0, "mpcTimeHeadway": 1.3, "mpcGrid": "op10s", "mpcBrakeDecel": 9.81, "mpcIterations": 1,
  "wTtc": 5.0, "wDist": 0.1, "wAccel": 10.0, "wJerk": 20.0, "aLeadTau": 1.5,
  "idmAMax": 1.0, "idmB": 1.5, "idmS0": 2.0, "idmT": 1.5, "idmDelta": 4.0, "cruiseSpeed": 33.0,
}
LINEAR_VARIANTS = ("fork", "paper")
# Kept here (not imported from the MPC module) so building CarParams does not load CasADi;
# tests/controls checks it equals mpc_problem.GRIDS.
MPC_GRIDS = ("op10s", "paper")
MAX_MPC_ITERATIONS = 50   # = the converged solve's iteration cap

# (BP field, V field) of every table interpolated over speed, by struct path
GAIN_TABLES = (
  ("longitudinalTuning", "kpBP", "kpV"), ("longitudinalTuning", "kiBP", "kiV"),
  ("", "gasMaxBP", "gasMaxV"), ("", "brakeMaxBP", "brakeMaxV"),
  ("plannerParams", "linearKBP", "linearKV"), ("plannerParams", "linearPBP", "linearPV"),
)
POSITIVE_TABLES = ("linearKV", "linearPV")   # slopes: the fork's curve divides by them
# field -> strict?: physical meaning requires these signs
POSITIVE = {"computeGbScale": True, "radarTimeStep": True, "longitudinalTuning.overshootAllowance": False,
            "plannerParams.jamDistance": True, "plannerParams.linearTimeHeadway": False,
            "plannerParams.maxRunawaySpeed": True, "plannerParams.mpcTimeHeadway": False,
            "plannerParams.mpcBrakeDecel": True, "plannerParams.aLeadTau": False,
            "plannerParams.wTtc": False, "plannerParams.wDist": False, "plannerParams.wAccel": False,
            "plannerParams.wJerk": False, "plannerParams.idmAMax": True, "plannerParams.idmB": True,
            "plannerParams.idmS0": False, "plannerParams.idmT": False, "plannerParams.idmDelta": True,
            "plannerParams.cruiseSpeed": True}


def new_car_params():
  CP = log.CarParams.new_message()
  CP.radarTimeStep = 0.05
  CP.minSpeedCan = 0.3
  CP.vEgoStopping = 0.5
  CP.vEgoStarting = 0.5
  CP.stoppingControl = True
  CP.openpilotLongitudinalControl = True
  CP.longitudinalTuning.overshootAllowance = 2.0
  for k, v in PLANNER_DEFAULTS.items():
    setattr(CP.plannerParams, k, v)
  return CP


def _fields(struct) -> list[str]:
  return list(struct.schema.fieldnames)


def apply_overrides(CP, overrides: dict) -> None:
  """Set CarParams fields by dotted path, e.g. {"longitudinalTuning.kf": 2.0, "planner": "mpc"}.
  An unknown path raises KeyError with close matches; a wrong type raises ValueError naming the
  field and the type it expects."""
  for path, value in overrides.items():
    *parents, leaf = path.split(".")
    target = CP
    for i, name in enumerate(parents):
      if name not in _fields(target):
        raise KeyError(_unknown(path, name, target))
      if _type_of(target, name)[0] != "struct":
        raise KeyError(f"CarParams field {'.'.join(parents[:i + 1])} has no fields (in override {path!r})")
      target = getattr(target, name)
    if leaf not in _fields(target):
      raise KeyError(_unknown(path, leaf, target))
    kind, expected = _type_of(target, leaf)
    if kind == "struct":
      raise ValueError(f"CarParams field {path} is a group of fields: set one of them, e.g. "
                       f"{path}.{_fields(getattr(target, leaf))[0]}")
    value = list(value) if isinstance(value, tuple) else value
    if not _type_ok(kind, value):
      raise ValueError(f"CarParams field {path}: expected {expected}, got {value!r}")
    try:
      setattr(target, leaf, value)
    except Exception:  # capnp: an enum name it does not know, an integer out of range
      raise ValueError(f"CarParams field {path}: expected {expected}, got {value!r}") from None


def _type_of(struct, name: str) -> tuple[str, str]:
  """(kind, description for errors) of a field: kind is number, integer, list, text, bool, enum, struct."""
  field = struct.schema.fields[name]
  t = field.proto.slot.type
  which = t.which()
  if which in ("float32", "float64"):
    return "number", "a number"
  if which.startswith(("int", "uint")):
    return "integer", "an integer" + (" >= 0" if which.startswith("uint") else "")
  if which == "list":
    return "list", "a non-empty JSON list of numbers, e.g. [0, 35]"
  if which == "enum":
    return "enum", "one of " + ", ".join(field.schema.enumerants)
  if which == "text":
    return "text", "text"
  if which == "bool":
    return "bool", "true or false"
  return which, which


def _is_number(v) -> bool:
  return isinstance(v, (int, float)) and not isinstance(v, bool)


def _type_ok(kind: str, value) -> bool:
  if kind == "number":
    return _is_number(value)
  if kind == "integer":
    return _is_number(value) and float(value).is_integer()
  if kind == "list":
    return isinstance(value, list) and all(_is_number(v) for v in value)
  if kind in ("text", "enum"):
    return isinstance(value, str)
  if kind == "bool":
    return isinstance(value, bool)
  return False


def _unknown(path: str, name: str, struct) -> str:
  close = difflib.get_close_matches(name, _fields(struct), n=3, cutoff=0.5)
  hint = f"; did you mean {', '.join(close)}?" if close else ""
  return f"unknown CarParams field {name!r} in override {path!r}{hint}"


def get_field(CP, path: str):
  """A CarParams field by dotted path, e.g. "plannerParams.mpcGrid"."""
  obj = CP
  for name in path.split("."):
    obj = getattr(obj, name)
  return obj


def validate_car_params(CP) -> None:
  """Raise ValueError naming the field for anything the control loop could not run on: gain tables
  (empty, BP/V lengths differ, not finite, BP not strictly increasing), non-finite or wrongly signed
  scalars, unknown planner variants."""
  for struct, bp_name, v_name in GAIN_TABLES:
    prefix = f"{struct}." if struct else ""
    parent = getattr(CP, struct) if struct else CP
    bp, v = list(getattr(parent, bp_name)), list(getattr(parent, v_name))
    where = f"CarParams {prefix}{bp_name}/{v_name}"
    if not bp or not v:
      raise ValueError(f"{where}: empty table (BP {bp}, V {v}); give at least one breakpoint and value")
    if len(bp) != len(v):
      raise ValueError(f"{where}: {len(bp)} breakpoints but {len(v)} values; the lengths must match")
    if not all(math.isfinite(x) for x in bp + v):
      raise ValueError(f"{where}: not finite (BP {bp}, V {v})")
    if v_name in POSITIVE_TABLES and min(v) <= 0.0:
      raise ValueError(f"{where}: values must be > 0, got {v}")
    if any(nxt <= cur for cur, nxt in zip(bp, bp[1:])):
      raise ValueError(f"CarParams {prefix}{bp_name}: breakpoints must be strictly increasing, got {bp}")
  for struct in ("", "longitudinalTuning", "plannerParams"):
    parent = getattr(CP, struct) if struct else CP
    for name in _fields(parent):
      if _type_of(parent, name)[0] == "number" and not math.isfinite(getattr(parent, name)):
        raise ValueError(f"CarParams {struct + '.' if struct else ''}{name}: not finite ({getattr(parent, name)})")
  for path, strict in POSITIVE.items():
    x = get_field(CP, path)
    if x < 0 or (strict and x == 0):
      raise ValueError(f"CarParams {path}: must be {'> 0' if strict else '>= 0'}, got {x:g}")
  pp = CP.plannerParams
  if pp.mpcIterations > MAX_MPC_ITERATIONS:
    raise ValueError(f"CarParams plannerParams.mpcIterations: must be 0 (iterate to convergence) or 1.."
                     f"{MAX_MPC_ITERATIONS} SQP iterations per call, got {pp.mpcIterations}")
  if pp.linearVariant not in LINEAR_VARIANTS:
    raise ValueError(f"CarParams plannerParams.linearVariant: {pp.linearVariant!r} is not one of "
                     f"{', '.join(LINEAR_VARIANTS)}")
  if pp.mpcGrid not in MPC_GRIDS:
    raise ValueError(f"CarParams plannerParams.mpcGrid: unknown MPC grid {pp.mpcGrid!r}; choose one of "
                     f"{', '.join(MPC_GRIDS)}")


class CarInterfaceBase:
  """A car port, in modern opendbc's shape; card and radard find it by CP.carName (car_helpers) and
  know nothing else about the car:

      CI = CarInterface(CP)
      CI.init(CP, can_send)                  # start-up on the bus, e.g. silencing the radar over UDS
      CI.ready                               # the start-up is done (card publishes CarParams then)
      msg = CI.update(can_packets)           # [(nanos, [(addr, dat, src), ...]), ...] -> carState Event
      carOutput, can_sends = CI.apply(CC, now_nanos)   # carControl -> what was encoded, and the frames

  Engagement is not the port's business: card applies selfdrive/car/engagement.py to its CarState.
  """

  def __init__(self, CP):
    self.CP = CP

  def init(self, CP, can_send) -> None:
    """Called by card (again every disable_ecu.RETRY_S) until `ready`; can_send takes a list of frames."""

  @property
  def ready(self) -> bool:
    return True

  def update(self, can_packets):
    raise NotImplementedError

  def apply(self, CC, now_nanos: int):
    raise NotImplementedError
