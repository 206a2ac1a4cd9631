"""Honda Bosch with longpilot's longitudinal control (REFERENCE §5), panda's semantics.

Engage: release (falling edge) of SET or RESUME while MAIN_ON. Disengage: MAIN or CANCEL, MAIN_ON
off, brake (rising edge, or held while moving), an invalid required message (bad checksum, 5 wrong
counters) or one lagging > max(10 periods, 1 s), a lost host heartbeat. Gas does not disengage;
it blocks longitudinal commands. TX: allowlist on bus 1, ACC_CONTROL bounds, tester-present only on
the radar's UDS address. Seeing our own ACC ids from the car side (the radar still talking, or a
relay fault) blocks all TX for good.
"""
from __future__ import annotations

from opendbc.can.checksums import honda_checksum
from opendbc.can.dbc import load_dbc
from panda_shim.safety.base import MAX_WRONG_COUNTERS, RxCheck, SafetyMode, SafetyModel

DBC_NAME = "honda_civic_hatchback_ex_2017_can_generated"
PT_BUS = 1
ACC_CONTROL, ACC_CONTROL_ON, BRAKE_COMMAND, ACC_HUD, RADAR_HUD = 0x1DF, 0x1EF, 0x1FA, 0x30C, 0x39F
RADAR_UDS = 0x18DAB0F1
TESTER_PRESENT = bytes.fromhex("023e800000000000")
TX_ALLOWED = {ACC_CONTROL, ACC_CONTROL_ON, BRAKE_COMMAND, ACC_HUD, RADAR_HUD, RADAR_UDS}
RELAY_IDS = {ACC_CONTROL, ACC_CONTROL_ON, ACC_HUD, RADAR_HUD}

ACCEL_RAW_MIN, ACCEL_RAW_MAX = -350, 200
GAS_RAW_MIN, GAS_RAW_MAX, GAS_INACTIVE = 0, 2000, -30000
BUTTON_MAIN, BUTTON_CANCEL, BUTTON_SET, BUTTON_RESUME = 1, 2, 3, 4
MOVING_SPEED_KPH = 0.36   # 0.1 m/s


class HondaBoschLong(SafetyModel):
  mode = SafetyMode.HONDA_BOSCH_LONG
  rx_checks = [RxCheck(0x296, PT_BUS, 25.0), RxCheck(0x158, PT_BUS, 100.0), RxCheck(0x17C, PT_BUS, 100.0),
               RxCheck(0x326, PT_BUS, 10.0)]

  def __init__(self, param: int = 0):
    super().__init__(param)
    dbc = load_dbc(DBC_NAME)
    self.msgs = {m.address: m for m in dbc.messages.values()}
    self._checks = {c.address: c for c in self.rx_checks}
    acc = dbc.messages["ACC_CONTROL"]
    self.accel_sig, self.gas_sig = acc.signal("ACCEL_COMMAND"), acc.signal("GAS_COMMAND")
    self.cruise_main = False
    self.buttons_prev = 0
    self.gas_pressed = False
    self.brake_pressed = False
    self.brake_pressed_prev = False
    self._module_brake = False     # BRAKE_MODULE's bit, combined with POWERTRAIN_DATA's
    self.vehicle_moving = False

  # --- RX ---------------------------------------------------------------------------
  def _valid(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    spec = self.msgs.get(address)
    if spec is None or bus != PT_BUS:
      return True
    if len(data) != spec.size:
      return False
    if spec.checksum is not None and spec.checksum.raw(data) != honda_checksum(address, data):
      return False
    check = self._checks.get(address)
    if spec.counter is not None and check is not None:
      value = spec.counter.raw(data)
      if check.counter is not None and value != (check.counter + 1) & spec.counter.mask:
        check.wrong_counters = min(check.wrong_counters + 1, MAX_WRONG_COUNTERS)
      elif check.wrong_counters > 0:
        check.wrong_counters -= 1
      check.counter = value
      if check.wrong_counters >= MAX_WRONG_COUNTERS:
        return False
    if check is not None:
      check.last_us = t_us
      check.lagging = False
    return True

  def rx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    self.counters.rx_total += 1
    if address in RELAY_IDS and bus == PT_BUS:
      self.relay_malfunction = True   # another controller (the stock radar) is driving: never TX again
      self.controls_allowed = False
    if not self._valid(address, data, bus, t_us):
      self.counters.rx_invalid += 1
      self.controls_allowed = False
      return False
    if bus != PT_BUS:
      return True
    if address == 0x158:      # ENGINE_DATA
      self.vehicle_moving = self.msgs[address].signal("XMISSION_SPEED").raw(data) * 0.01 > MOVING_SPEED_KPH
    elif address == 0x17C:    # POWERTRAIN_DATA
      spec = self.msgs[address]
      self.gas_pressed = spec.signal("PEDAL_GAS").raw(data) != 0
      self._brake(bool(spec.signal("BRAKE_PRESSED").raw(data)) or self._module_brake)
    elif address == 0x1BE:    # BRAKE_MODULE
      self._module_brake = bool(self.msgs[address].signal("BRAKE_PRESSED").raw(data))
    elif address == 0x326:    # SCM_FEEDBACK
      self.cruise_main = bool(self.msgs[address].signal("MAIN_ON").raw(data))
      if not self.cruise_main:
        self.controls_allowed = False
    elif address == 0x296:    # SCM_BUTTONS
      button = self.msgs[address].signal("CRUISE_BUTTONS").raw(data)
      if button in (BUTTON_MAIN, BUTTON_CANCEL):
        self.controls_allowed = False
      elif self.buttons_prev in (BUTTON_SET, BUTTON_RESUME) and button != self.buttons_prev and self.cruise_main:
        self.controls_allowed = self._engage_allowed()
      self.buttons_prev = button
    return True

  def _engage_allowed(self) -> bool:
    healthy = not any(c.lagging or c.wrong_counters >= MAX_WRONG_COUNTERS for c in self.rx_checks)
    return healthy and not self.relay_malfunction and not self.heartbeat_lost

  def _brake(self, pressed: bool) -> None:
    if pressed and (not self.brake_pressed_prev or self.vehicle_moving):
      self.controls_allowed = False
    self.brake_pressed = pressed
    self.brake_pressed_prev = pressed

  # --- TX ---------------------------------------------------------------------------
  @property
  def longitudinal_allowed(self) -> bool:
    return self.controls_allowed and not self.gas_pressed

  def tx_hook(self, address: int, data: bytes, bus: int, t_us: int) -> bool:
    if self.relay_malfunction or self.heartbeat_lost or address not in TX_ALLOWED or bus != PT_BUS:
      return self._count_tx(address, False)
    if address == ACC_CONTROL:
      if len(data) != 8:
        return self._count_tx(address, False)
      accel, gas = self.accel_sig.raw(data), self.gas_sig.raw(data)
      if self.longitudinal_allowed:
        ok = ACCEL_RAW_MIN <= accel <= ACCEL_RAW_MAX and (GAS_RAW_MIN <= gas <= GAS_RAW_MAX or gas == GAS_INACTIVE)
      else:
        ok = accel == 0 and gas == GAS_INACTIVE
      return self._count_tx(address, ok)
    if address == BRAKE_COMMAND:
      return self._count_tx(address, self.longitudinal_allowed or not any(data))
    if address == RADAR_UDS:
      return self._count_tx(address, data == TESTER_PRESENT)
    return self._count_tx(address, True)

  def fwd_hook(self, bus: int, address: int) -> int:
    # Radar side <-> camera side pass through; the powertrain bus is not forwarded.
    return {0: 2, 2: 0}.get(bus, -1)
