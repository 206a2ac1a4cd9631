"""Replay: process replay on the reference logs, captures in python-can formats, export, fit, redrive."""
import csv
import random
import warnings

import can
import numpy as np
import pytest

from selfdrive.controls.controlsd import Controlsd
from tests.conftest import shared_data
from tools.lib.logreader import LogReader
from tools.replay.can_capture import (
  CanFrames,
  CaptureWarning,
  check_dbc_matches,
  frames_from_events,
  parse_channel_map,
  read_capture,
)
from tools.replay.export import acc_table, add_signals, write_table
from tools.replay.process_replay import CONFIGS, check_process
from tools.replay.reference import REFERENCE_DIR, REFERENCES

REF = {name: list(LogReader(REFERENCE_DIR / name / "rlog.zst")) for name in REFERENCES}


@pytest.mark.parametrize("name", sorted(REFERENCES))
@pytest.mark.parametrize("process", sorted(CONFIGS))
def test_process_replay_passes_on_reference_logs(name, process):
  res = check_process(process, REF[name])
  assert res.ok, res.report()
  assert res.compared > 100


def test_process_replay_fails_readably_when_a_gain_changes():
  def stiffer(CP):
    b = CP.as_builder()
    b.longitudinalTuning.kpV = [2.0 * v for v in CP.longitudinalTuning.kpV]
    return Controlsd(b.as_reader())
  res = check_process("controlsd", REF["linear_pi"], make=stiffer)
  assert not res.ok
  report = res.report()
  assert report.startswith("controlsd: FAILED")
  assert "carControl[" in report and ": logged " in report and ", replayed " in report and "more" in report
  assert any("controlsState[" in d and ".upAccelCmd: logged " in d for d in res.diffs)


def _sim_frames():
  frames = frames_from_events(REF["linear_pi"])
  keep = frames.t < 3.0
  return CanFrames(frames.t[keep], frames.address[keep], [d for d, k in zip(frames.data, keep) if k],
                   frames.bus[keep], "sim")


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".csv", ".trc"])
def test_python_can_format_round_trip(tmp_path, suffix):
  frames = _sim_frames()
  path = tmp_path / f"capture{suffix}"
  channel_name = {0: "can0", 1: "can1", 2: "can2"}
  with can.Logger(str(path)) as writer:
    for t, a, d, b in zip(frames.t, frames.address, frames.data, frames.bus):
      channel = channel_name[int(b)] if suffix == ".log" else int(b)
      writer.on_message_received(can.Message(timestamp=1000.0 + float(t), arbitration_id=int(a), data=d,
                                             is_extended_id=int(a) > 0x7FF, channel=channel))
  cmap = None
  if suffix == ".trc":   # PCAN TRC numbers channels from 1
    cmap = {c + 1: c for c in range(3)} | {str(c + 1): c for c in range(3)}
  if suffix == ".csv":             # python-can's CSV has no channel column: everything is one bus, named here
    cmap = {"*": 1}
  with warnings.catch_warnings():
    warnings.simplefilter("error", CaptureWarning)   # a complete file reads without any warning
    got = read_capture(path, cmap)
  assert len(got) == len(frames)
  expected = [(int(a), d) for a, d in zip(frames.address, frames.data)]
  assert [(int(a), d) for a, d in zip(got.address, got.data)] == expected
  assert got.bus.tolist() == (frames.bus.tolist() if suffix != ".csv" else [1] * len(frames))
  np.testing.assert_allclose(got.t - got.t[0], frames.t - frames.t[0], atol=2e-3)


def test_unknown_capture_format_lists_accepted(tmp_path):
  p = tmp_path / "capture.xyz"
  p.write_text("nope")
  with pytest.raises(ValueError, match=r"unknown capture format '\.xyz'; accepted: \.log \(candump -L\).*\.blf"):
    read_capture(p)


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_truncated_capture_keeps_what_is_readable_and_warns(tmp_path, suffix):
  frames = _sim_frames()
  path = tmp_path / f"cut{suffix}"
  with can.Logger(str(path)) as w:
    for t, a, d in zip(frames.t, frames.address, frames.data):
      w.on_message_received(can.Message(timestamp=float(t), arbitration_id=int(a), data=d, channel=1))
  data = path.read_bytes()
  path.write_bytes(data[: len(data) // 2 + 7])
  cut = r"(: read \d+ frames, then the file ends early|: after frame \d+: the capture is damaged here|:\d+: the last "
  with pytest.warns(CaptureWarning, match=rf"cut{suffix}{cut}line has no line end)"):
    got = read_capture(path)
  assert 0 < len(got) < len(frames)
  assert [int(a) for a in got.address] == [int(a) for a in frames.address[: len(got)]]


def test_channel_map_errors():
  with pytest.raises(ValueError, match="expected CHANNEL=BUS"):
    parse_channel_map("can0:1")
  assert parse_channel_map("can0=1,can1=0") == {"can0": 1, "can1": 0}


def test_export_columns_units_and_values(tmp_path):
  events = REF["mpc_pif"]
  table = acc_table(events)
  n_ctl = sum(e.which() == "controlsState" for e in events)
  assert len(table["t_s"]) == n_ctl
  for col in ("t_s", "v_ego_mps", "a_ego_mps2", "v_lead_mps", "d_rel_m", "v_target_mps", "a_target_mps2",
              "v_start_mps", "a_start_mps2", "v_pid_mps", "p_term_mps2", "i_term_mps2", "f_term_mps2",
              "control_mps2", "gb", "long_control_state"):
    assert col in table, col
  last_cs = [e.carState for e in events if e.which() == "carState"][-1]
  assert table["v_ego_mps"][-1] == pytest.approx(last_cs.vEgo)
  ctl = [e.controlsState for e in events if e.which() == "controlsState"]
  np.testing.assert_allclose(table["f_term_mps2"], [c.ufAccelCmd for c in ctl])
  frames = frames_from_events(events)
  add_signals(table, frames, "honda_civic_hatchback_ex_2017_can_generated", ["ENGINE_DATA.XMISSION_SPEED"], bus=1)
  assert table["ENGINE_DATA.XMISSION_SPEED"][-1] / 3.6 == pytest.approx(table["v_ego_mps"][-1], abs=0.1)
  out = write_table(table, tmp_path / "t.csv")
  with open(out) as f:
    rows = list(csv.reader(f))
  assert rows[0][0] == "t_s" and len(rows) == n_ctl + 1
  import pyarrow.parquet as pq
  pt = pq.read_table(write_table(table, tmp_path / "t.parquet"))
  assert pt.num_rows == n_ctl and "p_term_mps2" in pt.column_names
  with pytest.raises(ValueError, match="choose a .csv or .parquet"):
    write_table(table, tmp_path / "t.xlsx")


def test_truncated_rlog_export_warns_and_uses_the_rest(tmp_path):
  from tests.foundation.legacy_rlog import write_v1_rlog  # a version-1 file, whatever format the reference is in
  ref = list(LogReader(REFERENCE_DIR / "linear_pi" / "rlog.zst"))
  data = write_v1_rlog(tmp_path / "v1.zst", [e.as_builder().to_bytes() for e in ref], [e.logMonoTime for e in ref])
  data = data.read_bytes()
  cut = tmp_path / "rlog.zst"
  cut.write_bytes(data[: int(len(data) * 0.6)])
  from tools.lib.logreader import LogWarning
  with pytest.warns(LogWarning, match=r"rlog\.zst: offset 0: its zstd stream: read \d+ events \(not verified: it has "
                                      r"no checksum\); then the file ends inside this zstd frame \(cut short\)"):
    table = acc_table(LogReader(cut))
  assert len(table["t_s"]) > 100


def test_capture_of_another_car_is_a_clear_error(tmp_path):
  d = shared_data("comma2k19_rav4_can")
  addrs, datas, src = (np.load(d / f) for f in ("raw_can_address.npy", "raw_can_data.npy", "raw_can_src.npy"))
  t = np.load(d / "raw_can_t.npy")
  n = 5000
  frames = CanFrames(t[:n], addrs[:n], [bytes(x).ljust(8, b"\0") for x in datas[:n]], src[:n], "rav4")
  wrong_car = r"none of its \d+ CAN ids .* is a message of DBC honda_civic.*WHEEL_SPEEDS share"
  with pytest.raises(ValueError, match=wrong_car):
    check_dbc_matches(frames, "honda_civic_hatchback_ex_2017_can_generated")
  check_dbc_matches(frames, "toyota_rav4_2017_pt_subset")   # the right DBC is fine
  table = add_signals({"t_s": t[:n:50]}, frames, "toyota_rav4_2017_pt_subset", ["SPEED.SPEED"], bus=0)
  assert np.nanmax(table["SPEED.SPEED"]) > 10.0


def test_fit_actuator_recovers_the_simulated_strength():
  from tools.replay.fit_actuator import fit_from_table
  from tools.sim.lockstep import Platoon, VehicleConfig
  from tools.sim.scenarios import Sine
  from tools.sim.simulated_civic import ActuatorModel
  strength = 0.8
  r = Platoon(Sine(v0=22.0, amplitude=2.0, frequency_hz=0.1, t_start=3.0),
              [VehicleConfig(actuator=ActuatorModel(strength))], 40.0).run()
  # rebuild the table from the simulator's trace through the same fit code path as a drive's export
  f = r.followers[0]
  table = {"t_s": r.t, "gb": f["gb"], "a_ego_mps2": f["a"], "sim_a_true_mps2": f["a"],
           "enabled": f["enabled"].astype(float), "long_control_state": f["state"].astype(float)}
  fit = fit_from_table(table)
  assert fit.per_sign
  assert fit.c_pos == pytest.approx(strength * 2.0 / 0.6, rel=0.03)   # Bosch map: 2.0 m/s^2 at gb 0.6
  assert fit.c_neg == pytest.approx(strength * 3.5, rel=0.03)
  assert fit.recommended_S_strong < fit.recommended_S_perfect


def test_fit_actuator_without_engagement_is_a_clear_error():
  from tools.replay.fit_actuator import fit_from_table
  t = np.arange(0, 10, 0.01)
  z = np.zeros_like(t)
  with pytest.raises(ValueError, match="was the stack engaged"):
    fit_from_table({"t_s": t, "gb": z, "a_ego_mps2": z, "enabled": z, "long_control_state": z})


def test_redrive_a_can_capture_reproduces_the_commands(tmp_path):
  from tools.replay.redrive import redrive
  from tools.sim.lockstep import VehicleConfig
  events = REF["linear_pi"]
  frames = frames_from_events(events)
  path = tmp_path / "capture.log"
  with can.Logger(str(path)) as w:
    for t, a, d, b in zip(frames.t, frames.address, frames.data, frames.bus):
      w.on_message_received(can.Message(timestamp=float(t), arbitration_id=int(a), data=d,
                                        is_extended_id=int(a) > 0x7FF, channel=f"can{int(b)}"))
  r = redrive(read_capture(path), tmp_path / "out", VehicleConfig("linear"))
  route, sent = r.route, r.sent
  assert r.car_state_valid > 0.95
  out = list(LogReader(route))
  gb_new = [e.carControl.actuators.gb for e in out if e.which() == "carControl"]
  gb_old = [e.carControl.actuators.gb for e in events if e.which() == "carControl"]
  assert len(gb_new) == len(gb_old) and sent > 0
  np.testing.assert_allclose(gb_new, gb_old, atol=1e-5)
  assert any(g != 0 for g in gb_new)


def test_play_to_a_bus_through_the_safety_model():
  from tools.replay.can_player import play
  from tools.sim.civic_can import CarInputs, CivicCanEmitter
  emit = CivicCanEmitter()
  t, a, d, b = [], [], [], []
  for k in range(30):
    for addr, dat, bus in emit.frames(k, CarInputs(v=20.0)):
      t.append(k * 0.01)
      a.append(addr)
      d.append(dat)
      b.append(bus)
    t.append(k * 0.01)          # frames "the device sent": a nonzero accel while not engaged
    a.append(0x1DF)
    d.append(bytes.fromhex("8ad0a0ed40000003"))
    b.append(129)
  frames = CanFrames(np.array(t), np.array(a), d, np.array(b), "test")
  chan = f"lp-play-{random.randrange(1 << 30)}"
  rx = can.Bus(interface="virtual", channel=chan)
  try:
    stats = play(frames, "virtual", {1: chan}, speed=10.0, safety_mode="honda_bosch_long")
    got = []
    while (m := rx.recv(0.05)) is not None:
      got.append(m.arbitration_id)
  finally:
    rx.shutdown()
  assert stats.blocked == 30 and 0x1DF not in got
  assert stats.played == len(got) and 0x158 in got
