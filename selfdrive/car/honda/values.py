"""Honda Civic 2019 Bosch: the car's constants (REFERENCE §2, §4)."""
from __future__ import annotations

from dataclasses import dataclass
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
ACCEL_GB_BP, ACCEL_GB_V = (-1.0, 0.0, 0.6), (-3.5, 0.0, 2.0)   # gb -> ACCEL_COMMAND m/s^2
GAS_GB_BP, GAS_GB_V = [0.0, 0.6], [0.0, 2000.0]                # gb -> GAS_COMMAND
GAS_INACTIVE = -30000

# Gas limit (gb) over speed, by planner: the fork's MPC branch used this Bosch schedule; the linear branch
# a flat 0.6 (where the Bosch mapping saturates at 2.0 m/s^2: integrating past it is windup). REFERENCE §7.
GAS_MAX = {
  "mpc": ([0.0, 5.0, 10.0, 22.0, 35.0], [0.36, 0.24, 0.19, 0.17, 0.16]),
  "linear": ([0.0], [0.6]),
  "idm": ([0.0], [0.6]),   # the IDM branches are not documented: the linear branch's flat limit
}
BRAKE_MAX = ([0.0], [1.0])


@dataclass(frozen=True)
class Preset:
  """One low-level controller setting: PI(F) gain tables over speed (BP in m/s) and S of gb = control / S.
  REFERENCE §3 gives the experiments, §7 the values the authors ran on the car."""
  name: str
  description: str
  kp_bp: tuple[float, ...] = tuple(KP_BP)
  kp_v: tuple[float, ...] = tuple(KP_V)
  ki_bp: tuple[float, ...] = tuple(KI_BP)
  ki_v: tuple[float, ...] = tuple(KI_V)
  kf: float = KF
  compute_gb_scale: float = 3.0   # S = c of the paper's gb2accel: the "perfect" actuator


def _scaled(v: list[float], k: float) -> tuple[float, ...]:
  return tuple(k * x for x in v)


# a*(v) = 1.0 (1 - v/40) + 0.5 is linear in v, so a two-point table over [0, 40] m/s is exact there
# (and flat beyond, as every gain table): k_p = a*/2, k_i = k_p/10.
_INITIAL_KP = (0.75, 0.25)

PRESETS: dict[str, Preset] = {p.name: p for p in (
  Preset("default", "k_p0, k_i0, k_f0 (Civic defaults), S = 3"),
  Preset("stock", "k_p0, k_i0, k_f0, S = 4.8 (openpilot's Bosch value)", compute_gb_scale=4.8),
  Preset("p_only", "k_p0, k_i = 0 (I-term experiment, B)", ki_v=(0.0, 0.0)),
  Preset("kp_x2", "2 k_p0 (P-gain experiment, B)", kp_v=_scaled(KP_V, 2.0)),
  Preset("kf_x2", "k_f = 2 (F-gain experiment, B)", kf=2.0),
  Preset("fast", "paper text: 1.0 k_p0, 0.33 k_i0 = [0.06, 0.04], 1.2 k_f0, S = 3", ki_v=(0.06, 0.04), kf=1.2),
  Preset("slow", "paper text: 0.5 k_p0 = [0.6, 0.4, 0.25], 0.33 k_i0, 1.0 k_f0, S = 5",
         kp_v=_scaled(KP_V, 0.5), ki_v=(0.06, 0.04), compute_gb_scale=5.0),
  Preset("fast_fork", "fast as run on the car: k_i [0.06, 0.03]", ki_v=(0.06, 0.03), kf=1.2),
  Preset("slow_fork", "slow as run on the car: k_p [0.6, 0.4, 0.2], k_i [0.06, 0.03], S = 5",
         kp_v=(0.6, 0.4, 0.2), ki_v=(0.06, 0.03), compute_gb_scale=5.0),
  Preset("initial", "the paper's initial gains: k_p = a*(v)/2, a*(v) = 1.0 (1 - v/40) + 0.5, k_i = k_p/10",
         kp_bp=(0.0, 40.0), kp_v=_INITIAL_KP, ki_bp=(0.0, 40.0), ki_v=_scaled(list(_INITIAL_KP), 0.1)),
)}

# Cruise buttons (SCM_BUTTONS.CRUISE_BUTTONS)
class CruiseButtons:
  NONE = 0
  MAIN = 1
  CANCEL = 2
  DECEL_SET = 3
  RES_ACCEL = 4
