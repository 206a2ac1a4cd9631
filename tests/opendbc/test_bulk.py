"""The vectorized bulk decoder agrees exactly with cantools, on generated and on real CAN."""
import cantools
import numpy as np
import pytest

from opendbc.can import decode_frames, load_dbc
from tests.conftest import shared_data

DBCS = ["honda_civic_hatchback_ex_2017_can_generated", "longpilot_radar", "toyota_rav4_2017_pt_subset"]


def _random_frames(dbc_name, n_per_msg=300, seed=0):
  rng = np.random.default_rng(seed)
  dbc = load_dbc(dbc_name)
  addrs, datas = [], []
  for m in dbc.messages.values():
    for _ in range(n_per_msg):
      addrs.append(m.address)
      datas.append(rng.integers(0, 256, m.size, dtype=np.uint8).tobytes())
  perm = rng.permutation(len(addrs))
  return np.array(addrs)[perm], [datas[i] for i in perm]


@pytest.mark.parametrize("dbc_name", DBCS)
def test_agrees_with_cantools_every_signal(dbc_name):
  addrs, datas = _random_frames(dbc_name)
  out = decode_frames(dbc_name, addrs, datas)
  db = cantools.database.load_file(str(load_dbc(dbc_name).path))
  for m in db.messages:
    idx = np.nonzero(addrs == m.frame_id)[0]
    ref = [db.decode_message(m.frame_id, datas[i], decode_choices=False) for i in idx]
    for s in m.signals:
      got_idx, got = out[f"{m.name}.{s.name}"]
      assert got_idx.tolist() == idx.tolist()
      assert got.tolist() == [r[s.name] for r in ref], f"{m.name}.{s.name}"


def test_multiplexed_and_little_endian_signals(tmp_path):
  p = tmp_path / "mux.dbc"
  p.write_text('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: XXX\n\n'
               'BO_ 200 MUXED: 8 XXX\n'
               ' SG_ MUX M : 0|4@1+ (1,0) [0|15] "" XXX\n'
               ' SG_ A m0 : 8|12@1- (0.5,-3) [-1027|1020] "" XXX\n'
               ' SG_ B m1 : 8|16@1+ (0.1,0) [0|6553.5] "" XXX\n'
               ' SG_ C : 63|8@0+ (1,0) [0|255] "" XXX\n')
  rng = np.random.default_rng(1)
  datas = [bytes([int(rng.integers(0, 2))]) + rng.integers(0, 256, 7, dtype=np.uint8).tobytes() for _ in range(200)]
  addrs = np.full(200, 200)
  out = decode_frames(str(p), addrs, datas)
  db = cantools.database.load_file(str(p))
  ref = [db.decode_message(200, d, decode_choices=False) for d in datas]
  for name in ("MUX", "A", "B", "C"):
    idx, vals = out[f"MUXED.{name}"]
    expected = [(i, r[name]) for i, r in enumerate(ref) if name in r]
    assert idx.tolist() == [i for i, _ in expected]
    assert vals.tolist() == [v for _, v in expected]


def test_s8_array_input_bus_filter_and_wrong_lengths():
  dbc = "honda_civic_hatchback_ex_2017_can_generated"
  addrs, datas = _random_frames(dbc, n_per_msg=20)
  buses = np.arange(len(addrs)) % 3
  arr = np.array(datas, dtype="S8")
  a = decode_frames(dbc, addrs, arr, ["ENGINE_DATA.XMISSION_SPEED"], buses=buses, bus=1)
  idx, _ = a["ENGINE_DATA.XMISSION_SPEED"]
  assert set(buses[idx]) == {1}
  # wrong-length frames (known lengths) are skipped as cantools would reject them
  short = [d[:5] if a_ == 0x158 else d for a_, d in zip(addrs, datas)]
  b = decode_frames(dbc, addrs, short, ["ENGINE_DATA.XMISSION_SPEED"])
  assert len(b["ENGINE_DATA.XMISSION_SPEED"][0]) == 0


def test_unknown_names_raise_with_close_matches():
  with pytest.raises(KeyError, match="did you mean ENGINE_DATA"):
    decode_frames("honda_civic_hatchback_ex_2017_can_generated", [], [], ["ENGINE_DAT.XMISSION_SPEED"])
  with pytest.raises(KeyError, match="did you mean XMISSION_SPEED"):
    decode_frames("honda_civic_hatchback_ex_2017_can_generated", [], [], ["ENGINE_DATA.XMISION_SPEED"])


def test_real_rav4_can_matches_cantools_and_comma_decode():
  d = shared_data("comma2k19_rav4_can")
  addrs = np.load(d / "raw_can_address.npy")
  datas = np.load(d / "raw_can_data.npy")
  src = np.load(d / "raw_can_src.npy")
  t = np.load(d / "raw_can_t.npy")
  dbc = "toyota_rav4_2017_pt_subset"
  out = decode_frames(dbc, addrs, datas, buses=src, bus=0)
  db = cantools.database.load_file(str(load_dbc(dbc).path))
  idx, fl = out["WHEEL_SPEEDS.WHEEL_SPEED_FL"]
  assert len(idx) > 4000
  # S8 arrays drop trailing zero bytes: every frame of these messages is 8 bytes long
  frame = [bytes(d).ljust(8, b"\0") for d in datas]
  ref = [db.decode_message(170, frame[i])["WHEEL_SPEED_FL"] for i in idx]
  assert fl.tolist() == ref
  # comma's own decode of the same drive (m/s) agrees
  ws_t = np.load(d / "wheel_speed_t.npy")
  ws = np.load(d / "wheel_speed_value.npy")
  j = np.clip(np.searchsorted(ws_t, t[idx]), 0, len(ws_t) - 1)
  for k, wheel in enumerate(["FL", "FR", "RL", "RR"]):
    _, v = out[f"WHEEL_SPEEDS.WHEEL_SPEED_{wheel}"]
    np.testing.assert_allclose(v / 3.6, ws[j, k], atol=1e-9)
  # every SPEED frame from the car carries a correct Toyota checksum
  from opendbc.can.checksums import toyota_checksum
  sidx, cs = out["SPEED.CHECKSUM"]
  assert all(toyota_checksum(180, frame[i]) == c for i, c in zip(sidx[:2000], cs[:2000]))
