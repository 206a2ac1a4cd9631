"""`longpilot realdata openacc FILE ... --out OUT`: string stability of real ACC platoons (OpenACC), our models
calibrated to each car, and our stack driven behind each real leader.

Writes OUT/realdata.json, OUT/report.html, OUT/platoon.csv (the cleaned speeds, smoothed accelerations
and spacings) and figures (time_space.png, speed.png, spacing_fit.png, drive.png) for one FILE; with
several FILEs, one such folder per file (OUT/<file stem>/) and OUT/index.html. Prints a summary table
per file. Exit 2 on a usage error or an unreadable file
(one line naming the file and what is wrong).
"""
from __future__ import annotations

import argparse
import html
import sys
from pathlib import Path

import numpy as np

from tools.realdata.analysis import MODELS, AnalysisOptions
from tools.realdata.calibrate import FitOptions
from tools.realdata.openacc import OpenAccError
from tools.realdata.oscillations import OscillationOptions
from tools.realdata.quality import QualityOptions
from tools.realdata.stack import STACK_ENGINES, STACK_PLANNERS


def _csv_list(kind: str, allowed: tuple[str, ...] | None = None):
  def parse(text: str) -> tuple[str, ...]:
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    if not items:
      raise argparse.ArgumentTypeError(f"{kind}: expected a comma-separated list")
    if allowed is not None:
      bad = [x for x in items if x not in allowed]
      if bad:
        raise argparse.ArgumentTypeError(f"{kind}: unknown {bad[0]!r}; choose from {', '.join(allowed)}")
    return items
  return parse


def _vehicles(text: str) -> tuple[int, ...]:
  try:
    out = tuple(int(x) for x in text.split(",") if x.strip())
  except ValueError:
    raise argparse.ArgumentTypeError(f"expected vehicle numbers like 2,3,5 (1 is the lead), got {text!r}") from None
  if not out:
    raise argparse.ArgumentTypeError("expected at least one vehicle number")
  return out


def _window(text: str) -> tuple[float, float]:
  a, sep, b = text.partition(":")
  try:
    t0, t1 = float(a), float(b)
  except ValueError:
    raise argparse.ArgumentTypeError(f"expected START:END in s (the file's Time), got {text!r}") from None
  if not sep or not t1 > t0:
    raise argparse.ArgumentTypeError(f"expected START:END with END > START, got {text!r}")
  return t0, t1


def _bounded(strict: bool):
  """A finite number > 0 (strict) or >= 0."""
  want = "> 0" if strict else ">= 0"

  def parse(text: str) -> float:
    try:
      x = float(text)
    except ValueError:
      raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(x) or x < 0 or (strict and x == 0):
      raise argparse.ArgumentTypeError(f"expected a finite number {want}, got {text!r}")
    return x
  return parse


_positive, _nonneg = _bounded(True), _bounded(False)


def _count(text: str) -> int:
  try:
    n = int(text)
  except ValueError:
    raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
  if n < 1:
    raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
  return n


def build_parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="longpilot realdata", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = p.add_subparsers(dest="source", metavar="SOURCE")
  o = sub.add_parser("openacc", help="OpenACC platoon CSVs (ZalaZone and AstaZero layouts)",
                     description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  o.add_argument("files", nargs="+", type=Path, metavar="FILE")
  o.add_argument("--out", type=Path, default=Path("out/realdata"))
  o.add_argument("--cars", type=_csv_list("--cars"), default=None,
                 help="vehicle names, lead first, when the file has no Vehicle_order (AstaZero extracts)")
  o.add_argument("--followers", type=_vehicles, default=None, help="vehicle numbers to analyse, e.g. 2,3 (default all)")
  o.add_argument("--window", type=_window, default=None, metavar="START:END", help="analyse this Time range only (s)")
  o.add_argument("--models", type=_csv_list("--models", MODELS), default=MODELS,
                 help=f"follower models to calibrate (default {','.join(MODELS)})")
  o.add_argument("--stack", action="store_true",
                 help="also calibrate our full stack (S and gain scale free)")
  o.add_argument("--stack-engine", choices=tuple(STACK_ENGINES), default=AnalysisOptions.stack_engine,
                 help="engine of our stack for --stack and the drive: batch (multi-start least squares, default) or "
                      "lockstep (every daemon and the CAN frames; slow: a coarse grid and a short refinement)")
  o.add_argument("--stack-planners", type=_csv_list("--stack-planners", STACK_PLANNERS), default=("linear",),
                 help="planners of our stack for --stack and the drive (linear,mpc; default linear)")
  o.add_argument("--no-drive", action="store_true", help="do not drive our stack behind the real leaders")
  o.add_argument("--stack-window-s", type=_positive, default=AnalysisOptions.stack_window_s,
                 help="s of data the stack runs cover, around each follower's largest oscillation "
                      "(widened to hold it whole)")
  q = QualityOptions()
  o.add_argument("--bridge-max-s", type=_nonneg, default=q.bridge_max_s, help="longest gap bridged; longer are cut")
  o.add_argument("--jump-mps", type=_positive, default=q.jump_mps,
                 help="spacing rate beyond the measured relative speed that marks a GNSS jump (m/s)")
  o.add_argument("--max-accel", type=_positive, default=q.max_accel_mps2,
                 help="speed change rate that marks a speed jump (m/s^2)")
  o.add_argument("--min-segment-s", type=_nonneg, default=q.min_segment_s, help="shortest good stretch analysed (s)")
  o.add_argument("--accel-window-s", type=_positive, default=q.accel_window_s,
                 help="Savitzky-Golay window of the smoothed speed and acceleration (s)")
  osc = OscillationOptions()
  o.add_argument("--osc-min-dv", type=_positive, default=osc.min_dv_mps, help="smallest lead swing that counts (m/s)")
  o.add_argument("--max-lag-s", type=_positive, default=osc.max_lag_s,
                 help="longest delay of a follower's swing behind its leader's (s)")
  f = FitOptions()
  o.add_argument("--speed-weight", type=_nonneg, default=f.speed_weight_s,
                 help="weight (s) of the speed residual against the spacing residual (m)")
  o.add_argument("--starts", type=_count, default=f.starts, help="local refinements of the multi-start")
  o.add_argument("--screen", type=_count, default=f.screen, help="candidates screened per multi-start")
  o.add_argument("--grid", type=_count, default=f.grid,
                 help="grid values per parameter of the --stack calibration on the lockstep engine")
  o.add_argument("--seed", type=int, default=f.seed)
  o.add_argument("--no-plots", action="store_true", help="realdata.json only")
  o.add_argument("--quiet", action="store_true", help="no progress lines")
  return p


def options_from_args(a: argparse.Namespace) -> AnalysisOptions:
  return AnalysisOptions(
    quality=QualityOptions(a.bridge_max_s, a.jump_mps, a.max_accel, a.min_segment_s, a.accel_window_s),
    oscillation=OscillationOptions(a.osc_min_dv, a.max_lag_s),
    fit=FitOptions(speed_weight_s=a.speed_weight, starts=a.starts, screen=a.screen, grid=a.grid, seed=a.seed),
    models=tuple(a.models), stack=a.stack, stack_engine=a.stack_engine, stack_planners=tuple(a.stack_planners),
    drive=not a.no_drive,
    stack_window_s=a.stack_window_s, followers=a.followers, time_window=a.window,
    cars=list(a.cars) if a.cars else None)


def _index(out: Path, done: list[tuple[Path, dict]]) -> Path:
  rows = "".join(f"<tr><td><a href=\"{html.escape(d.name)}/report.html\">{html.escape(Path(j['file']).name)}</a></td>"
                 f"<td>{len(j['followers'])}</td><td>{len(j['oscillations'])}</td></tr>" for d, j in done)
  page = ("<!doctype html><html><head><meta charset=\"utf-8\"><title>longpilot realdata</title></head><body>"
          "<h1>longpilot realdata</h1><table border=1 cellpadding=4><tr><th>file</th><th>followers</th>"
          f"<th>lead oscillations</th></tr>{rows}</table></body></html>\n")
  path = out / "index.html"
  path.write_text(page)
  return path


def main(argv: list[str] | None = None) -> int:
  p = build_parser()
  a = p.parse_args(argv)
  if a.source is None:
    p.print_usage(sys.stderr)
    print("longpilot realdata: choose a SOURCE (openacc)", file=sys.stderr)
    return 2
  opt = options_from_args(a)
  try:
    opt.validate()
  except ValueError as e:
    print(f"longpilot realdata: {e}", file=sys.stderr)
    return 2
  from tools.realdata.analysis import analyse
  from tools.realdata.report import text_summary, write_all

  stems = [f.stem for f in a.files]
  dup = {s for s in stems if stems.count(s) > 1}
  done = []
  progress = None if a.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
  for f in a.files:
    out = a.out if len(a.files) == 1 else a.out / (f.stem if f.stem not in dup else f"{f.parent.name}_{f.stem}")
    try:
      an = analyse(str(f), opt, progress)
    except (OpenAccError, ValueError) as e:
      print(f"longpilot realdata: {e}", file=sys.stderr)
      return 2
    paths = write_all(an, out, plots=not a.no_plots)
    print(text_summary(an.json))
    print(f"  -> {paths.get('report', paths['realdata'])}")
    done.append((out, an.json))
  if len(done) > 1 and not a.no_plots:
    print(f"index: {_index(a.out, done)}")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
