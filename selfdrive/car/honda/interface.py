"""Honda Civic Bosch car interface: CarParams for a car, a preset and overrides."""
from __future__ import annotations

from selfdrive.car.honda.values import (
  CAR,
  CARGO_KG,
  DBC,
  KF,
  KI_BP,
  KI_V,
  KP_BP,
  KP_V,
  MASS_KG,
  PRESETS,
  RADAR_DBC,
  WHEELBASE_M,
)
from selfdrive.car.interfaces import apply_overrides, new_car_params

DEFAULT_CONTROLLER = {"linear": "pi", "mpc": "pif", "idm": "pif"}


class CarInterface:
  @staticmethod
  def get_params(candidate: str = CAR.HONDA_CIVIC_BOSCH_2019, preset: str = "default", planner: str = "linear",
                 overrides: dict | None = None):
    """CarParams builder for `candidate`. The controller defaults to PI for the linear planner and
    PIF for MPC and IDM (the paper's pairings); overrides may change any field."""
    if candidate not in set(CAR):
      raise ValueError(f"unknown car {candidate!r}; supported: {', '.join(CAR)}")
    if preset not in PRESETS:
      raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if planner not in DEFAULT_CONTROLLER:
      raise ValueError(f"unknown planner {planner!r}; choose linear, mpc or idm")
    kp_scale, ki_scale, kf_scale, gb_scale = PRESETS[preset]
    CP = new_car_params()
    CP.carName = "honda"
    CP.carFingerprint = str(candidate)
    CP.dbcName = DBC[candidate]
    CP.radarDbcName = RADAR_DBC
    CP.safetyModel = "hondaBoschLong"
    CP.mass = MASS_KG + CARGO_KG
    CP.wheelbase = WHEELBASE_M
    CP.preset = preset
    CP.planner = planner
    CP.controller = DEFAULT_CONTROLLER[planner]
    lt = CP.longitudinalTuning
    lt.kpBP, lt.kpV = KP_BP, [kp_scale * v for v in KP_V]
    lt.kiBP, lt.kiV = KI_BP, [ki_scale * v for v in KI_V]
    lt.kf = kf_scale * KF
    CP.computeGbScale = gb_scale
    # gb saturates where the Bosch mapping saturates (0.6 -> 2.0 m/s^2): integrating past it is windup
    CP.gasMaxBP, CP.gasMaxV = [0.0], [0.6]
    CP.brakeMaxBP, CP.brakeMaxV = [0.0], [1.0]
    CP.longitudinalActuatorDelay = 0.5
    apply_overrides(CP, overrides or {})
    if CP.computeGbScale <= 0:
      raise ValueError(f"computeGbScale (S) must be > 0, got {CP.computeGbScale}")
    return CP.as_reader()
