"""`longpilot sweep`: many platoon configs on the batch engine, locally or on a Dask cluster.

  longpilot sweep --grid computeGbScale=2,3,4,5 --grid kp_scale=0.5,1,2 --out out/sweep
  longpilot sweep --random actuator_lag_s=0:0.5 --random actuator_strength=0.5:1.5 --samples 200 --out out/rnd
  longpilot sweep sweep.yaml --workers 2 --out out/s         # a sweep file (YAML or JSON: tools/sweep/spec.py)
  longpilot sweep --map ktau-default --out out/ktau          # a preset map (--list-maps)
  longpilot sweep ... --scheduler tcp://10.0.0.5:8786        # the same chunks on a Dask cluster
  longpilot sweep ... --resume                               # skip the chunks already in OUT

Writes OUT/results.parquet (a row per config x follower: config_id, every swept field by name, every metric
of metrics.json), OUT/sweep.json (definition, versions, executor, wall time, configs/s), OUT/report.html with
heatmaps of the max amplification over each pair of swept fields (string-stable region outlined) and
OUT/chunks/ (one Parquet file per finished chunk, written atomically: a killed sweep loses at most the chunks in
flight, one per worker; --resume runs only the missing ones).

Bad input (an unknown field, a value out of range, a broken sweep file, an unreachable scheduler) is one line
on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from tools.sim.cli import Bounded, OneLineParser, one_line
from tools.sim.scenarios import SCENARIOS


def build_parser() -> argparse.ArgumentParser:
  from tools.sweep.maps import MAPS
  p = OneLineParser(prog="longpilot sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("file", nargs="?", type=Path, default=None, help="sweep file (.yaml/.yml or .json)")
  p.add_argument("--map", choices=list(MAPS), default=None, help="a preset sweep (see --list-maps)")
  p.add_argument("--list-maps", action="store_true", help="print the preset maps and exit")
  p.add_argument("--grid", action="append", default=[], metavar="NAME=v1,v2,...", help="a grid axis (repeatable)")
  p.add_argument("--random", action="append", default=[], metavar="NAME=LO:HI",
                 help="a uniform random field (repeatable; with --samples)")
  p.add_argument("--samples", type=Bounded(1, 10_000_000, integer=True), default=None,
                 help="random samples per grid point")
  p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                 help="a fixed setting by sweep NAME, e.g. planner=mpc or plannerParams.linearVariant=paper")
  p.add_argument("--scenario", choices=list(SCENARIOS), default=None)
  p.add_argument("--followers", type=Bounded(1, 100, integer=True), default=None)
  p.add_argument("--duration", type=Bounded(0.0, 3600.0, "s", lo_open=True), default=None,
                 help="s (default: the disturbance's end + 60 s)")
  p.add_argument("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=None)
  p.add_argument("--metrics", choices=["full", "stream"], default=None,
                 help="full (default): every metrics.json field, from traces; stream: the engine's streaming "
                      "metrics only (less memory and time)")
  p.add_argument("--chunk-configs", type=Bounded(1, 100_000, integer=True), default=None,
                 help="configs per chunk (default: 1/8 of the configs, at most 2048 vehicles with --metrics stream, "
                      "128 with full)")
  p.add_argument("--workers", type=Bounded(1, 1024, integer=True), default=None,
                 help="local worker processes (default: all cores)")
  p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run the chunks on a Dask cluster")
  p.add_argument("--scheduler-timeout", type=Bounded(0.0, 3600.0, "s", lo_open=True), default=30.0,
                 help="s to wait for the scheduler (default 30)")
  p.add_argument("--resume", action="store_true", help="continue the sweep in OUT: skip its finished chunks")
  p.add_argument("--no-report", action="store_true", help="skip report.html and its figures")
  p.add_argument("--no-progress", action="store_true", help="no progress bar")
  p.add_argument("--out", type=Path, default=Path("out/sweep"))
  return p


def definition_from_args(a: argparse.Namespace) -> tuple[dict, str]:
  """The sweep definition mapping from the file / map and the options (options add to / override the file)."""
  from tools.sweep.maps import MAPS
  from tools.sweep.spec import _parse_text, load_file, parse_grid_option, parse_random_option
  if a.file is not None and a.map is not None:
    raise ValueError("give a sweep file or --map, not both")
  if a.file is not None:
    data, where = load_file(a.file), f"sweep file {a.file}"
  elif a.map is not None:
    data, where = MAPS[a.map].definition(), f"--map {a.map}"
  else:
    data, where = {}, "sweep"
  data = {**data, "grid": dict(data.get("grid") or {}), "random": dict(data.get("random") or {}),
          "fixed": dict(data.get("fixed") or {})}
  for item in a.grid:
    name, values = parse_grid_option(item)
    data["grid"][name] = values
  for item in a.random:
    name, bounds = parse_random_option(item)
    data["random"][name] = bounds
  for item in a.set:
    name, sep, raw = item.partition("=")
    if not sep or not name.strip():
      raise ValueError(f"--set {item!r}: expected NAME=VALUE")
    data["fixed"][name.strip()] = _parse_text(raw)
  for key, opt in (("scenario", "scenario"), ("followers", "followers"), ("duration_s", "duration"),
                   ("seed", "seed"), ("metrics", "metrics"), ("samples", "samples"),
                   ("chunk_configs", "chunk_configs")):
    if getattr(a, opt) is not None:
      data[key] = getattr(a, opt)
  if a.grid or a.random or a.set:
    where = "sweep" if where == "sweep" else where + " with the options"
  return data, where


def executor_from_args(a: argparse.Namespace):
  from tools.sweep.run import DaskExecutor, LocalExecutor
  if a.scheduler is not None:
    if a.workers is not None:
      raise ValueError("--workers is for local runs; a Dask cluster has its own workers (drop --workers)")
    if not a.scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")) or "://" == a.scheduler[-3:]:
      raise ValueError(f"--scheduler {a.scheduler!r}: expected a Dask scheduler address like tcp://HOST:8786")
    return DaskExecutor(a.scheduler, a.scheduler_timeout)
  return LocalExecutor(a.workers or os.cpu_count() or 1)


def main(argv: list[str] | None = None) -> int:
  a = build_parser().parse_args(argv)
  if a.list_maps:
    from tools.sweep.maps import MAPS
    for name, m in MAPS.items():
      print(f"{name:<16} {m.doc}")
    return 0
  from tools.sweep.run import run_sweep
  from tools.sweep.spec import build
  try:
    data, where = definition_from_args(a)
    sweep = build(data, where)
    executor = executor_from_args(a)
  except (ValueError, KeyError, TypeError) as e:
    print(f"longpilot sweep: {one_line(e)}", file=sys.stderr)
    return 2
  from tools.analysis.outputs import interrupt_on_sigterm
  try:
    executor.connect()
    with interrupt_on_sigterm():
      info = run_sweep(sweep, a.out, executor, a.resume, progress=not a.no_progress)
  except ValueError as e:
    print(f"longpilot sweep: {one_line(e)}", file=sys.stderr)
    return 2
  except KeyboardInterrupt:
    print(f"longpilot sweep: interrupted; finished chunks are in {a.out / 'chunks'} (--resume continues)",
          file=sys.stderr)
    return 130
  finally:
    executor.close()
  if not a.no_report:
    from tools.sweep.report import write_report
    write_report(a.out, sweep)
  rate = f", {info['configs_per_s']:.2f} configs/s" if info["configs_per_s"] else ""
  print(f"{info['n_configs']} configs x {sweep.followers} followers ({info['configs_run']} run, "
        f"{info['chunks_resumed']} chunks resumed) in {info['wall_s']:.1f} s{rate} on {info['executor']}")
  print(f"results: {a.out / 'results.parquet'}" + ("" if a.no_report else f"\nreport:  {a.out / 'report.html'}"))
  return 0
