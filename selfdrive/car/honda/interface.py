"""Honda Civic Bosch car port: CarParams for a car, a preset and overrides; the port itself
(CarInterfaceBase): CarState from the powertrain bus, CarController frames, and the Bosch radar's UDS
silencing at start-up (opendbc's CarInterface.init -> disable_ecu)."""
from __future__ import annotations

from panda_shim.safety import HONDA_PARAM_BOSCH_LONG, SafetyMode, mode_name
from selfdrive.car.disable_ecu import EcuSilencer
from selfdrive.car.honda.carcontroller import CarController
from selfdrive.car.honda.carstate import CarState
from selfdrive.car.honda.hondacan import RADAR_UDS_ADDR
from selfdrive.car.honda.values import (
  BRAKE_MAX,
  CAR,
  CARGO_KG,
  DBC,
  GAS_MAX,
  MASS_KG,
  PRESETS,
  RADAR_DBC,
  WHEELBASE_M,
  CanBus,
)
from selfdrive.car.interfaces import CarInterfaceBase, apply_overrides, new_car_params, validate_car_params
from selfdrive.messaging import payload

DEFAULT_CONTROLLER = {"linear": "pi", "mpc": "pif", "idm": "pif"}
STOCK_RADAR_ACC_IDS = (0x1DF,)   # ACC_CONTROL: the Bosch radar sends it until it is silenced


class CarInterface(CarInterfaceBase):
  def __init__(self, CP):
    super().__init__(CP)
    self.CS = CarState(CP)
    self.cp = CarState.get_can_parser(CP)
    self.CC = CarController(CP)
    self.out = None     # the latest carState reader, for the controller
    self.radar = EcuSilencer(RADAR_UDS_ADDR, CanBus.powertrain, STOCK_RADAR_ACC_IDS) \
        if CP.openpilotLongitudinalControl else None

  def init(self, CP, can_send) -> None:
    if self.radar is not None:
      self.radar.request(can_send)

  @property
  def ready(self) -> bool:
    return self.radar is None or self.radar.done

  def update(self, can_packets):
    self.cp.update(can_packets)
    if self.radar is not None:
      self.radar.update(can_packets)
    msg = self.CS.update(self.cp)
    self.out = payload(msg, "carState")
    return msg

  def apply(self, CC, now_nanos: int):
    return self.CC.update(CC, self.out, now_nanos)

  @staticmethod
  def get_params(candidate: str = CAR.HONDA_CIVIC_BOSCH_2019, preset: str = "default", planner: str = "linear",
                 overrides: dict | None = None):
    """CarParams builder for `candidate`. The controller defaults to PI for the linear planner and
    PIF for MPC and IDM (the paper's pairings), the gas limit to the schedule the authors ran with
    that planner; overrides may change any field. Raises ValueError naming the field for a value the
    stack cannot run on (see validate_car_params)."""
    if candidate not in set(CAR):
      raise ValueError(f"unknown car {candidate!r}; supported: {', '.join(CAR)}")
    if preset not in PRESETS:
      raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if planner not in DEFAULT_CONTROLLER:
      raise ValueError(f"unknown planner {planner!r}; choose linear, mpc or idm")
    ps = PRESETS[preset]
    CP = new_car_params()
    CP.carName = "honda"
    CP.carFingerprint = str(candidate)
    CP.dbcName = DBC[candidate]
    CP.radarDbcName = RADAR_DBC
    CP.safetyModel = mode_name(SafetyMode.HONDA_BOSCH)
    CP.safetyParam = HONDA_PARAM_BOSCH_LONG if CP.openpilotLongitudinalControl else 0
    CP.mass = MASS_KG + CARGO_KG
    CP.wheelbase = WHEELBASE_M
    CP.preset = preset
    CP.planner = planner
    CP.controller = DEFAULT_CONTROLLER[planner]
    lt = CP.longitudinalTuning
    lt.kpBP, lt.kpV = list(ps.kp_bp), list(ps.kp_v)
    lt.kiBP, lt.kiV = list(ps.ki_bp), list(ps.ki_v)
    lt.kf = ps.kf
    CP.computeGbScale = ps.compute_gb_scale
    CP.gasMaxBP, CP.gasMaxV = GAS_MAX[planner]
    CP.brakeMaxBP, CP.brakeMaxV = BRAKE_MAX
    CP.longitudinalActuatorDelay = 0.5
    apply_overrides(CP, overrides or {})
    validate_car_params(CP)
    return CP.as_reader()
