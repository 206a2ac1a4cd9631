"""A panda-style harness: drive a safety model with real Civic frames, no bus."""
from opendbc.can import CANPacker, load_dbc
from panda_shim.safety import SafetyMode, make_safety
from selfdrive.car.honda.values import CruiseButtons
from tools.sim.civic_can import CarInputs, CivicCanEmitter

CIVIC = "honda_civic_hatchback_ex_2017_can_generated"
ACC = load_dbc(CIVIC).messages["ACC_CONTROL"]


class Harness:
  def __init__(self):
    self.safety = make_safety(SafetyMode.HONDA_BOSCH_LONG, param=0)
    self.emit = CivicCanEmitter()
    self.packer = CANPacker(CIVIC)
    self.frame = 0
    self.inputs = CarInputs(v=20.0)

  @property
  def t_us(self):
    return self.frame * 10_000

  def run(self, n=1, heartbeat=True, **inputs):
    for k, v in inputs.items():
      setattr(self.inputs, k, v)
    for _ in range(n):
      for addr, dat, bus in self.emit.frames(self.frame, self.inputs):
        self.safety.rx_hook(addr, dat, bus, self.t_us)
      if heartbeat:
        self.safety.heartbeat(self.t_us)
      self.safety.tick(self.t_us)
      self.frame += 1

  def press(self, button, hold=8, **inputs):
    self.run(hold, buttons=button, **inputs)
    self.run(8, buttons=CruiseButtons.NONE, **inputs)

  def engage(self):
    self.run(120)
    self.press(CruiseButtons.DECEL_SET)
    assert self.safety.controls_allowed
    return self

  def acc_frame(self, accel=0.0, gas=-30000):
    return self.packer.make_can_msg("ACC_CONTROL", 1, {"ACCEL_COMMAND": accel, "GAS_COMMAND": gas, "CONTROL_ON": 5})

  def tx(self, frame):
    addr, dat, bus = frame
    return self.safety.tx_hook(addr, dat, bus, self.t_us)


def raw_acc_frame(accel_raw: int, gas_raw: int) -> bytes:
  """An ACC_CONTROL payload with raw signal values the packer would refuse (for sweeps)."""
  a, g = ACC.signal("ACCEL_COMMAND"), ACC.signal("GAS_COMMAND")
  x = ((accel_raw & a.mask) << a.shift) | ((gas_raw & g.mask) << g.shift)
  return x.to_bytes(8, "big")
