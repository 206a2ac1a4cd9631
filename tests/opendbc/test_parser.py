"""CANParser validity rules (REFERENCE §4), one test per rule, and the opendbc API surface."""
import pytest

from opendbc.can import CANDefine, CANPacker, CANParser
from opendbc.can.parser import CAN_INVALID_CNT, MAX_BAD_COUNTER

CIVIC = "honda_civic_hatchback_ex_2017_can_generated"
MS = 1_000_000


def _frames(packer, n, period_ns=10 * MS, t0=0, **values):
  return [(t0 + i * period_ns, [packer.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 36.0, **values})])
          for i in range(n)]


def _parser():
  return CANParser(CIVIC, [("ENGINE_DATA", 100)], 1)


def test_valid_stream():
  p, cp = CANPacker(CIVIC), _parser()
  assert not cp.can_valid  # nothing seen yet
  updated = cp.update(_frames(p, 10))
  assert updated == {344}
  assert cp.can_valid and not cp.bus_timeout
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == pytest.approx(36.0)
  assert cp.vl[344] is cp.vl["ENGINE_DATA"]
  assert cp.ts_nanos["ENGINE_DATA"]["XMISSION_SPEED"] == 90 * MS
  assert len(cp.vl_all["ENGINE_DATA"]["XMISSION_SPEED"]) == 10
  assert cp.update_strings(_frames(p, 1, t0=100 * MS)) == {344}  # the old name still works


def test_bad_checksum_frame_dropped_and_counted():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update(_frames(p, 5))
  addr, dat, bus = p.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 99.0})
  bad = dat[:-1] + bytes([dat[-1] ^ 0x01])
  assert cp.update([(50 * MS, [(addr, bad, bus)])]) == set()
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == pytest.approx(36.0)  # value not updated
  assert cp.ts_nanos["ENGINE_DATA"]["XMISSION_SPEED"] == 40 * MS       # timestamp not updated
  assert cp.errors["checksum"] == 1
  assert cp.errors_by_address[344]["checksum"] == 1


def test_counter_skip_frame_dropped_and_counted():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update(_frames(p, 4))           # counters 0..3
  skip = p.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 99.0, "COUNTER": 2})  # expected 0
  assert cp.update([(40 * MS, [skip])]) == set()
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == pytest.approx(36.0)
  assert cp.errors["counter"] == 1
  assert cp.can_valid  # one skip is not yet invalid


def test_counter_fail_score_invalid_at_five_and_recovers():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update(_frames(p, 4))
  t = 40 * MS
  counter = 3
  for _ in range(MAX_BAD_COUNTER):  # every frame skips one counter value
    assert cp.can_valid
    counter = (counter + 2) % 4
    cp.update([(t, [p.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 1.0, "COUNTER": counter})])])
    t += 10 * MS
  assert not cp.can_valid  # score reached 5: bus invalid immediately
  assert cp.errors["counter"] == MAX_BAD_COUNTER
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == pytest.approx(36.0)
  # a good frame lowers the score by one
  nxt = (counter + 1) % 4
  cp.update([(t, [p.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 2.0, "COUNTER": nxt})])])
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == pytest.approx(2.0)
  assert cp.can_valid


def test_timeout_after_ten_periods_then_five_invalid_checks():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update(_frames(p, 10))                       # last frame at 90 ms
  empty = [(90 * MS + 100 * MS, [])]              # exactly 10 periods later: not yet timed out
  cp.update(empty)
  assert cp.can_valid
  for k in range(CAN_INVALID_CNT - 1):            # timed out, but fewer than 5 invalid checks
    cp.update([(90 * MS + 101 * MS + k * MS, [])])
    assert cp.can_valid
  cp.update([(90 * MS + 110 * MS, [])])           # the 5th consecutive invalid check
  assert not cp.can_valid


def test_one_valid_check_resets_the_invalid_count():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update(_frames(p, 10))
  for k in range(CAN_INVALID_CNT - 1):
    cp.update([(200 * MS + k * MS, [])])
  cp.update(_frames(p, 1, t0=205 * MS))
  for k in range(CAN_INVALID_CNT - 1):
    cp.update([(206 * MS + k, [])])
  assert cp.can_valid


def test_missing_message_is_invalid():
  p = CANPacker(CIVIC)
  cp = CANParser(CIVIC, [("ENGINE_DATA", 100), ("POWERTRAIN_DATA", 100)], 1)
  cp.update(_frames(p, 20))
  assert not cp.can_valid  # POWERTRAIN_DATA never seen


def test_bus_timeout_at_most_500ms():
  p = CANPacker(CIVIC)
  cp = CANParser(CIVIC, [("SCM_FEEDBACK", 1)], 1)  # 10x period = 10 s, bus timeout capped at 500 ms
  assert cp.bus_timeout_threshold_ns == 500 * MS
  cp.update([(0, [p.make_can_msg("SCM_FEEDBACK", 1, {"MAIN_ON": 1})])])
  cp.update([(500 * MS, [])])
  assert not cp.bus_timeout
  cp.update([(501 * MS, [])])
  assert cp.bus_timeout
  cp.update([(502 * MS, [p.make_can_msg("SCM_FEEDBACK", 1, {"MAIN_ON": 1})])])
  assert not cp.bus_timeout


def test_bus_timeout_uses_fastest_message_threshold():
  cp = _parser()
  assert cp.bus_timeout_threshold_ns == 100 * MS


def test_wrong_length_dropped_and_counted():
  p, cp = CANPacker(CIVIC), _parser()
  addr, dat, bus = p.make_can_msg("ENGINE_DATA", 1, {"XMISSION_SPEED": 10.0})
  assert cp.update([(0, [(addr, dat[:7], bus), (addr, dat + b"\x00", bus)])]) == set()
  assert cp.errors["length"] == 2


def test_unknown_address_counted_other_bus_ignored():
  p, cp = CANPacker(CIVIC), _parser()
  cp.update([(0, [(0x7A1, b"\x00" * 8, 1), p.make_can_msg("ENGINE_DATA", 0, {"XMISSION_SPEED": 5.0})])])
  assert cp.errors["unknown_address"] == 1
  assert cp.vl["ENGINE_DATA"]["XMISSION_SPEED"] == 0.0  # bus 0 frame is not for this parser
  # a DBC message that was not subscribed is not an error
  cp.update([(MS, [p.make_can_msg("WHEEL_SPEEDS", 1, {})])])
  assert cp.errors["unknown_address"] == 1


def test_parser_unknown_message_close_match():
  with pytest.raises(KeyError, match="did you mean ENGINE_DATA"):
    CANParser(CIVIC, [("ENGINE_DAT", 100)], 1)


def test_candefine_value_tables():
  dv = CANDefine(CIVIC).dv
  assert dv["SCM_BUTTONS"]["CRUISE_BUTTONS"][3] == "DECEL_SET"
  assert dv["SCM_BUTTONS"]["CRUISE_BUTTONS"][4] == "RES_ACCEL"
  assert dv[662] is dv["SCM_BUTTONS"]


def test_imports_match_opendbc_paths():
  from opendbc.can.packer import CANPacker as P2
  from opendbc.can.parser import CANDefine as D2
  from opendbc.can.parser import CANParser as C2
  assert (P2, C2, D2) == (CANPacker, CANParser, CANDefine)
