"""DBC loading: our files strict in cantools, opendbc's quirks with warnings, malformed files."""
import cantools
import pytest

from opendbc.can import CANPacker, CANParser, DBCError, DBCWarning, decode_frames, load_dbc
from opendbc.can.dbc import DBC_PATH

HEADER = 'VERSION ""\n\nNS_ :\n    CM_\n\nBS_:\n\nBU_: XXX\n\n'


@pytest.mark.parametrize("name", ["honda_civic_hatchback_ex_2017_can_generated", "longpilot_radar",
                                  "toyota_rav4_2017_pt_subset"])
def test_our_dbcs_load_strict(name):
  db = cantools.database.load_file(str(DBC_PATH / f"{name}.dbc"), strict=True)
  assert db.messages


def test_civic_dbc_has_every_reference_message():
  dbc = load_dbc("honda_civic_hatchback_ex_2017_can_generated")
  expected = {"ACC_CONTROL": (0x1DF, 8), "ACC_CONTROL_ON": (0x1EF, 8), "ACC_HUD": (0x30C, 8),
              "RADAR_HUD": (0x39F, 8), "POWERTRAIN_DATA": (0x17C, 8), "ENGINE_DATA": (0x158, 8),
              "WHEEL_SPEEDS": (0x1D0, 8), "CAR_SPEED": (0x309, 8), "STANDSTILL": (0x1B0, 7),
              "SCM_BUTTONS": (0x296, 4), "SCM_FEEDBACK": (0x326, 8), "BRAKE_MODULE": (0x1BE, 3)}
  for name, (addr, size) in expected.items():
    m = dbc.messages[name]
    assert (m.address, m.size) == (addr, size)
    assert m.checksum is not None
  assert dbc.messages["WHEEL_SPEEDS"].counter is None  # checksum only


def _write(tmp_path, body, name="quirky.dbc"):
  p = tmp_path / name
  p.write_text(HEADER + body)
  return p


def test_quirk_comment_without_signal_name(tmp_path):
  p = _write(tmp_path, 'BO_ 100 MSG: 8 XXX\n SG_ A : 7|8@0+ (1,0) [0|255] "" XXX\n\n'
                       'CM_ SG_ 100 "opendbc writes these";\n')
  with pytest.warns(DBCWarning, match=rf"{p.name}:13: CM_ SG_ 100 has no signal name"):
    dbc = load_dbc(p)
  assert "MSG" in dbc.messages


def test_quirk_29bit_id_without_extended_flag(tmp_path):
  body = ('BO_ 419364865 UDS_MSG: 8 XXX\n SG_ B : 7|8@0+ (1,0) [0|255] "" XXX\n\n'
          'CM_ SG_ 419364865 B "a comment on a signal of that message";\n'
          'VAL_ 419364865 B 1 "ONE" 0 "ZERO" ;\n')
  p = _write(tmp_path, body, "ext.dbc")
  with pytest.warns(DBCWarning, match=rf"{p.name}:10: message UDS_MSG has 29-bit id 0x18ff0001"):
    dbc = load_dbc(p)
  m = dbc.database.get_message_by_name("UDS_MSG")
  assert m.is_extended_frame and m.frame_id == 0x18FF0001
  addr, dat, _ = CANPacker(str(p)).make_can_msg("UDS_MSG", 0, {"B": 7})
  assert addr == 0x18FF0001
  cp = CANParser(str(p), [("UDS_MSG", 0)], 0)
  cp.update([(1, [(addr, dat, 0)])])
  assert cp.vl["UDS_MSG"]["B"] == 7
  out = decode_frames(str(p), [addr], [dat])
  assert out["UDS_MSG.B"][1].tolist() == [7]


def test_malformed_syntax_names_file_and_line(tmp_path):
  p = _write(tmp_path, 'BO_ 100 MSG: 8 XXX\n SG_ A : 7|8@0+ (1,0) [0|255] "" XXX\n SG_ B 7|8@0+ oops\n')
  with pytest.raises(DBCError, match=rf"{p.name}:12: "):
    load_dbc(p)


def test_overlapping_signals_name_file_line_and_problem(tmp_path):
  p = _write(tmp_path, 'BO_ 100 MSG: 8 XXX\n SG_ A : 7|8@0+ (1,0) [0|255] "" XXX\n'
                       ' SG_ B : 3|8@0+ (1,0) [0|255] "" XXX\n')
  with pytest.raises(DBCError, match=rf"{p.name}:\d+: .*overlapping"):
    load_dbc(p)


def test_signal_outside_message(tmp_path):
  p = _write(tmp_path, 'BO_ 100 MSG: 2 XXX\n SG_ A : 39|8@0+ (1,0) [0|255] "" XXX\n')
  with pytest.raises(DBCError, match=rf"{p.name}:\d+: "):
    load_dbc(p)


def test_unknown_dbc_name_suggests():
  with pytest.raises(FileNotFoundError, match="did you mean honda_civic_hatchback_ex_2017_can_generated"):
    load_dbc("honda_civic_hatchback_ex_2017_can_generate")
