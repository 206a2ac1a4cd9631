"""Safety models. `make_safety(SafetyMode.HONDA_BOSCH_LONG, param=0)` -> a SafetyModel."""
from __future__ import annotations

from panda_shim.safety.base import AllOutput, Elm327, NoOutput, SafetyMode, SafetyModel
from panda_shim.safety.honda_bosch import HondaBoschLong

_MODELS: dict[SafetyMode, type[SafetyModel]] = {
  SafetyMode.NO_OUTPUT: NoOutput,
  SafetyMode.ELM327: Elm327,
  SafetyMode.HONDA_BOSCH_LONG: HondaBoschLong,
  SafetyMode.ALL_OUTPUT: AllOutput,
}

__all__ = ["SafetyMode", "SafetyModel", "make_safety"]


def make_safety(mode: SafetyMode | int | str, param: int = 0) -> SafetyModel:
  if isinstance(mode, str):
    try:
      mode = SafetyMode[mode.upper()]
    except KeyError:
      raise ValueError(f"unknown safety mode {mode!r}; choose one of {', '.join(m.name for m in SafetyMode)}") from None
  try:
    return _MODELS[SafetyMode(mode)](param)
  except ValueError:
    raise ValueError(f"unknown safety mode {mode!r}; choose one of {', '.join(m.name for m in SafetyMode)}") from None
