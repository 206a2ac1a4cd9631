"""`longpilot replay <command>`: work with recorded drives (our rlogs and python-can captures).

  export ROUTE --out T.csv|T.parquet [--signal MSG.SIG ...]   one table per route
  plot ROUTE --out DIR                                          speed / P-I-F terms / spacing PNGs
  fit-actuator ROUTE                                            fit a = c * gb, recommend S
  process ROUTE [--process controlsd ...]                       process replay: compare outputs
  redrive CAPTURE --out DIR                                     run the stack on a CAN-only capture
  play CAPTURE --interface socketcan --channel 1=can1 [--safety honda_bosch_long]
  regen-reference                                               rebuild tests/replay/reference

Damaged logs and captures give everything readable with a warning naming file and offset (or line);
a capture whose timestamps jump by more than --max-gap (default 10 s) is refused unless --split is
given (then each continuous piece is handled on its own). Outputs appear only when a run succeeds.
Bad options and files: one line naming them, exit 2.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from selfdrive.car.car_helpers import add_car_args, parse_overrides
from selfdrive.common.cli_args import ArgumentParser, finite_float, int_range, output_dir, output_file, run_cli
from tools.lib.logreader import LogReader
from tools.replay.can_capture import MAX_GAP_S, PANDA_BUSES


def _events(path: str) -> list:
  return list(LogReader(path))


def _frames(a, path: str):
  from tools.replay.can_capture import load_frames, parse_channel_map
  return load_frames(path, parse_channel_map(a.channel_map))


def _pieces(a, frames):
  from tools.replay.can_capture import capture_pieces
  return capture_pieces(frames, a.max_gap, a.split)


def cmd_export(a) -> int:
  from opendbc.can import decode_frames
  from tools.replay.can_capture import check_dbc_matches, is_rlog
  from tools.replay.export import acc_table, add_signals, concat_tables, grid_table, write_table
  if a.bus is not None and a.bus not in PANDA_BUSES:
    raise ValueError(f"--bus {a.bus}: expected a panda bus ({', '.join(map(str, PANDA_BUSES))})")
  if a.signal:
    decode_frames(a.dbc, [], [], a.signal)   # unknown --dbc / MSG.SIG: say so before reading anything
  table = acc_table(_events(a.route)) if is_rlog(a.route) else None
  rows = table is not None and len(table["t_s"]) > 0
  if not a.signal and not rows:
    kind = "no controlsState in this log" if table is not None else "a CAN capture has no ACC variables"
    raise ValueError(f"{a.route}: {kind}; ask for CAN signals with --signal MSG.SIG")
  if a.signal:
    frames = _frames(a, a.route)
    check_dbc_matches(frames, a.dbc)
    if rows:      # the log's own rows (controlsState): signals looked up by time, no grid to fill
      add_signals(table, frames.sorted(), a.dbc, a.signal, a.bus)
    else:         # a 10 ms grid over each continuous piece, never over a gap
      table = concat_tables([add_signals(grid_table(p), p, a.dbc, a.signal, a.bus) for p in _pieces(a, frames)])
  out = write_table(table, Path(a.out))
  print(f"wrote {out}: {len(table['t_s'])} rows x {len(table)} columns")
  return 0


def cmd_plot(a) -> int:
  from tools.replay.export import acc_table
  from tools.replay.plot import plot_table
  table = acc_table(_events(a.route))
  if not len(table["t_s"]):
    raise ValueError(f"{a.route}: no controlsState in this log: nothing to plot")
  for p in plot_table(table, Path(a.out), Path(a.route).name):
    print(f"wrote {p}")
  return 0


def cmd_fit(a) -> int:
  from tools.replay.export import acc_table
  from tools.replay.fit_actuator import fit_from_table
  table = acc_table(_events(a.route))
  if not len(table["t_s"]):
    raise ValueError(f"{a.route}: no controlsState in this log: nothing to fit")
  fit = fit_from_table(table)
  print(json.dumps(fit.as_dict(), indent=2))
  sign = f"c+ = {fit.c_pos:.3f}, c- = {fit.c_neg:.3f} (per sign)" if fit.per_sign else f"c = {fit.c:.3f}"
  print(f"\ngb2accel: {sign} m/s^2 per gb, lag {fit.lag_s:.2f} s, residual {fit.residual_rms_mps2:.3f} m/s^2 rms\n"
        f"compute_gb S: {fit.recommended_S_perfect:.2f} for a perfect actuator, "
        f"{fit.recommended_S_strong:.2f} for a strong one (damps oscillations): --param computeGbScale=...")
  return 0


def cmd_process(a) -> int:
  from tools.replay.process_replay import CONFIGS, ReplayLog, check_process
  events = ReplayLog(LogReader(a.route).raw())   # parsed once for every process checked
  ok = True
  for name in a.process or list(CONFIGS):
    res = check_process(name, events)
    print(res.report())
    ok &= res.ok
  return 0 if ok else 1


def cmd_redrive(a) -> int:
  from selfdrive.car.car_helpers import car_params_from_args
  from tools.replay.redrive import redrive_pieces
  from tools.sim.lockstep import VehicleConfig
  CP = car_params_from_args(a)     # bad car options fail before the capture is read
  pieces = _pieces(a, _frames(a, a.capture))
  cfg = VehicleConfig(a.planner, a.preset, parse_overrides(a.param))
  for r in redrive_pieces(pieces, Path(a.out), cfg, CP, max_gap_s=a.max_gap):
    print(f"re-drove {r.frames} frames; the stack's log: {r.route}--0/rlog.zst ({r.sent} frames passed the safety "
          f"model; car CAN valid in {100 * r.car_state_valid:.1f}% of carStates)")
  return 0


def cmd_play(a) -> int:
  from panda_shim.can_config import parse_channels
  from tools.replay.can_player import play
  channels = parse_channels(a.channel) or {1: "can1"}
  for piece in _pieces(a, _frames(a, a.capture)):
    stats = play(piece, a.interface, channels, a.speed, a.safety, max_gap_s=a.max_gap)
    print(f"played {stats.played} frames, blocked {stats.blocked}, worst lateness {stats.late_max_ms:.1f} ms")
  return 0


def cmd_regen(a) -> int:
  from tools.replay.reference import regenerate
  for p in regenerate():
    print(f"wrote {p}")
  return 0


def _capture_args(p: argparse.ArgumentParser) -> None:
  p.add_argument("--channel-map", default=None, metavar="CH=BUS,...",
                 help="capture channel -> panda bus, e.g. can0=0,can1=1; '*=1' for every other (or no) channel")
  p.add_argument("--max-gap", type=finite_float(0.0, None, lo_open=True), default=MAX_GAP_S, metavar="S",
                 help=f"largest timestamp jump between frames in one drive (default {MAX_GAP_S:g} s)")
  p.add_argument("--split", action="store_true", help="a capture with larger jumps: handle each piece on its own")


def build_parser() -> argparse.ArgumentParser:
  import can

  from panda_shim.safety import SafetyMode
  p = ArgumentParser(prog="longpilot replay", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
  e = sub.add_parser("export", help="route -> CSV/Parquet table")
  e.add_argument("route")
  e.add_argument("--out", required=True, type=output_file(".csv", ".parquet"), help="T.csv or T.parquet")
  e.add_argument("--signal", action="append", default=[], metavar="MSG.SIG", help="decoded CAN signal (repeatable)")
  e.add_argument("--dbc", default="honda_civic_hatchback_ex_2017_can_generated", help="DBC name or path for --signal")
  e.add_argument("--bus", type=int_range(0, 255), default=None, help="only frames of this panda bus for --signal")
  _capture_args(e)
  e.set_defaults(fn=cmd_export)
  pl = sub.add_parser("plot", help="paper-style figures of a route")
  pl.add_argument("route")
  pl.add_argument("--out", required=True, type=output_dir, help="directory for the PNGs")
  pl.set_defaults(fn=cmd_plot)
  f = sub.add_parser("fit-actuator", help="fit gb -> acceleration, recommend S")
  f.add_argument("route")
  f.set_defaults(fn=cmd_fit)
  pr = sub.add_parser("process", help="process replay against the log's own outputs")
  pr.add_argument("route")
  pr.add_argument("--process", action="append", choices=["card", "radard", "plannerd", "controlsd"])
  pr.set_defaults(fn=cmd_process)
  r = sub.add_parser("redrive", help="run the stack on a CAN-only capture, write an rlog")
  r.add_argument("capture")
  r.add_argument("--out", required=True, type=output_dir)
  _capture_args(r)
  add_car_args(r)
  r.set_defaults(fn=cmd_redrive)
  y = sub.add_parser("play", help="replay a capture onto CAN buses in real time")
  y.add_argument("capture")
  y.add_argument("--interface", default="socketcan", choices=sorted(can.VALID_INTERFACES), metavar="INTERFACE",
                 help="a python-can interface: socketcan, udp_multicast, virtual, ...")
  y.add_argument("--channel", action="append", default=[], metavar="BUS=CHANNEL")
  y.add_argument("--speed", type=finite_float(0.01, 100.0), default=1.0, help="x real time, 0.01..100")
  y.add_argument("--safety", default=None, choices=[m.name.lower() for m in SafetyMode], metavar="MODE",
                 help="a safety mode the device-sent frames must pass, e.g. honda_bosch_long")
  _capture_args(y)
  y.set_defaults(fn=cmd_play)
  g = sub.add_parser("regen-reference", help="regenerate the reference logs used by CI")
  g.set_defaults(fn=cmd_regen)
  return p


def main(argv: list[str] | None = None) -> int:
  p = build_parser()
  return run_cli(p.prog, lambda: (lambda a: a.fn(a))(p.parse_args(argv)))
