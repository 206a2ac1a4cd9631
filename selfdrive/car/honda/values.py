"""Honda Civic 2019 Bosch: the car's constants (REFERENCE §2, §4)."""
from __future__ import annotations

from enum import StrEnum


class CAR(StrEnum):
  HONDA_CIVIC_BOSCH_2019 = "HONDA_CIVIC_BOSCH_2019"


DBC = {CAR.HONDA_CIVIC_BOSCH_2019: "honda_civic_hatchback_ex_2017_can_generated"}
RADAR_DBC = "longpilot_radar"

# Panda bus numbers: 0 radar side, 1 powertrain, 2 camera side.
class CanBus:
  radar = 0
  powertrain = 1
  camera = 2


MASS_KG = 1326.0
CARGO_KG = 136.0          # openpilot 0.8.x adds this to every car's curb weight
WHEELBASE_M = 2.70

# Longitudinal tuning (accel units: control = kp e + ki int(e) + kf a_pid, then gb = control / S)
KP_BP, KP_V = [0.0, 5.0, 35.0], [1.2, 0.8, 0.5]
KI_BP, KI_V = [0.0, 35.0], [0.18, 0.12]
KF = 1.0

# Bosch command mapping (the authors' carcontroller)
ACCEL_GB_BP, ACCEL_GB_V = [-1.0, 0.0, 0.6], [-3.5, 0.0, 2.0]   # gb -> ACCEL_COMMAND m/s^2
GAS_GB_BP, GAS_GB_V = [0.0, 0.6], [0.0, 2000.0]                # gb -> GAS_COMMAND
GAS_INACTIVE = -30000

# Presets: (kp scale, ki scale, kf scale, S). fast/slow are the authors' real-car settings.
PRESETS: dict[str, tuple[float, float, float, float]] = {
  "default": (1.0, 1.0, 1.0, 3.0),
  "stock": (1.0, 1.0, 1.0, 4.8),
  "fast": (1.0, 0.33, 1.2, 3.0),
  "slow": (0.5, 0.33, 1.0, 5.0),
}

# Cruise buttons (SCM_BUTTONS.CRUISE_BUTTONS)
class CruiseButtons:
  NONE = 0
  MAIN = 1
  CANCEL = 2
  DECEL_SET = 3
  RES_ACCEL = 4
