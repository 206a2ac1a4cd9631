"""`longpilot sim`: a platoon of simulated Civics, each running the full stack, lockstep.

Defaults: the paper's oscillation (lead 25 -> 30 -> 25 m/s), 5 followers, linear planner + PI,
Civic defaults. A run lasts until every follower has settled (|v - v_final| < 0.1 m/s for the last
20 s, at most 120 s after the lead's disturbance ends) unless --duration is given. Writes to --out
(atomically: a failed run leaves an earlier run's output untouched): one rlog route per follower,
metrics.json (strict JSON), config.json, PNG figures and report.html; prints a summary table.

Mixed platoons: --vehicles FILE.json, a list with one object per follower, e.g.
  [{"planner": "mpc", "preset": "fast"}, {"actuator_strength": 0.6}, {"params": {"computeGbScale": 5}}]
(keys: planner, preset, params, actuator_strength, actuator_lag, actuator_delay; missing keys take
the command-line values).

Bad input (an option out of range, a broken file) is one line on stderr and exit status 2.

Engines (--engine): lockstep (default) runs every daemon's step class over the Civic's real CAN frames and
writes one rlog route per follower; batch runs the same platoon through the batch engine (tools/sim/batch:
the same numeric code on arrays, the CAN path's effects reproduced, equal to lockstep within 1e-6 m/s for
linear and IDM, 1e-3 m/s for the MPC) and writes NO rlogs. Both write metrics.json, config.json, the
figures, the report and traces.parquet (one row per vehicle and 10 ms step; --no-traces skips it).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, fields, replace
from pathlib import Path

from selfdrive.car.car_helpers import parse_overrides
from selfdrive.car.honda.values import PRESETS
from selfdrive.common.realtime import DT_CTRL
from tools.analysis.outputs import one_line
from tools.sim.lockstep import Platoon, VehicleConfig
from tools.sim.scenarios import MAX_DURATION_S, SCENARIOS, make_scenario, params_help, parse_scenario_params
from tools.sim.simulated_civic import ActuatorModel, RadarModel
from tools.sim.switches import SWITCHES

PLANNERS = ("linear", "mpc", "idm")
ENGINES = {"lockstep": 100, "batch": 100}   # engine -> the most followers it runs
STOP_CHECK_TICKS = 100              # until-settled runs ask the stop test every 1 s of driving
SETTLE_TIMEOUT_S = 120.0               # until-settled runs stop at most this long after the disturbance ends
VEHICLE_KEYS = {"planner", "preset", "params", "actuator_strength", "actuator_lag", "actuator_delay"}


class OneLineParser(argparse.ArgumentParser):
  """Usage errors as one line naming the option (argparse prints the whole usage block)."""

  def error(self, message: str):
    self.exit(2, f"{self.prog}: {message} (see --help)\n")


class Bounded:
  """argparse type: a finite number in [lo, hi] ((lo, hi] when lo_open), with its unit in messages."""

  def __init__(self, lo: float, hi: float, unit: str = "", lo_open: bool = False, integer: bool = False):
    self.lo, self.hi, self.unit, self.lo_open, self.integer = lo, hi, unit, lo_open, integer

  @property
  def range_text(self) -> str:
    return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{' ' + self.unit if self.unit else ''}"

  def check(self, value, what: str):
    """The value as a number, or ValueError naming `what`."""
    try:
      bad = isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
    except OverflowError:   # an int too large for a float
      bad = True
    if not bad:
      bad = ((self.integer and value != int(value)) or not (value > self.lo if self.lo_open else value >= self.lo)
             or value > self.hi)
    if bad:
      kind = "an integer" if self.integer else "a finite number"
      raise ValueError(f"{what}: {value!r} is out of range; expected {kind} in {self.range_text}")
    return int(value) if self.integer else float(value)

  def __call__(self, text: str):
    try:
      value = int(text) if self.integer else float(text)
    except ValueError:
      raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if self.integer else 'a number'}; "
                                       f"expected {self.range_text}") from None
    try:
      return self.check(value, "value")
    except ValueError as e:
      raise argparse.ArgumentTypeError(str(e).removeprefix("value: ")) from None


DURATION = Bounded(0.0, MAX_DURATION_S, "s", lo_open=True)
STRENGTH = Bounded(0.0, 10.0, "", lo_open=True)
LAG = Bounded(0.0, 10.0, "s")
DELAY = Bounded(0.0, 5.0, "s")
NOISE_DIST = Bounded(0.0, 50.0, "m")
NOISE_SPEED = Bounded(0.0, 20.0, "m/s")
PROBABILITY = Bounded(0.0, 1.0)
SEED = Bounded(0, 2**32 - 1, integer=True)


def build_parser() -> argparse.ArgumentParser:
  p = OneLineParser(prog="longpilot sim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                    epilog="scenario parameters (--scenario-param NAME=VALUE, default and range):\n" + params_help())
  p.add_argument("--planner", choices=PLANNERS, default="linear")
  p.add_argument("--preset", choices=list(PRESETS), default="default")
  p.add_argument("--followers", type=Bounded(1, max(ENGINES.values()), integer=True), default=5,
                 help=f"1..{ENGINES['lockstep']} for the lockstep engine (default 5)")
  p.add_argument("--scenario", choices=[*SCENARIOS, "csv"], default="oscillation")
  p.add_argument("--scenario-param", action="append", default=[], metavar="NAME=VALUE",
                 help="a parameter of the scenario (repeatable; list below)")
  p.add_argument("--lead-csv", type=Path, default=None, help="CSV with Time and Speed1 columns for --scenario csv")
  p.add_argument("--duration", type=DURATION, default=None,
                 help=f"s, {DURATION.range_text} (default: until every follower has settled, at most "
                      f"{SETTLE_TIMEOUT_S:g} s after the disturbance ends; the sine runs its "
                      f"{SCENARIOS['sine'].default_duration_s:g} s)")
  p.add_argument("--actuator-strength", type=STRENGTH, default=1.0,
                 help=f"a = strength * ACCEL_COMMAND, {STRENGTH.range_text}")
  p.add_argument("--actuator-lag", type=LAG, default=0.0, help=f"first-order lag time constant, {LAG.range_text}")
  p.add_argument("--actuator-delay", type=DELAY, default=0.0, help=f"pure delay, {DELAY.range_text}")
  p.add_argument("--radar-noise-dist", type=NOISE_DIST, default=0.0, help=f"std-dev, {NOISE_DIST.range_text}")
  p.add_argument("--radar-noise-speed", type=NOISE_SPEED, default=0.0, help=f"std-dev, {NOISE_SPEED.range_text}")
  p.add_argument("--radar-dropout", type=PROBABILITY, default=0.0,
                 help=f"probability a scan misses the lead, {PROBABILITY.range_text}")
  p.add_argument("--param", action="append", default=[], metavar="FIELD=VALUE",
                 help="CarParams override for every follower, e.g. longitudinalTuning.kf=2.0 (repeatable)")
  p.add_argument("--param-file", type=Path, default=None,
                 help="JSON object of CarParams overrides (e.g. `longpilot tune`'s tuned.json); --param wins")
  p.add_argument("--vehicles", type=Path, default=None, help="JSON list of per-follower settings")
  p.add_argument("--sim-switch", action="append", default=[], choices=list(SWITCHES), metavar="NAME",
                 help="take an element out of the run (repeatable): " +
                      "; ".join(f"{k}: {v}" for k, v in SWITCHES.items()))
  p.add_argument("--mpc-solver", choices=["auto", "compiled", "casadi"], default="auto")
  p.add_argument("--engine", choices=list(ENGINES), default="lockstep",
                 help="lockstep: every daemon's step class, the full CAN path, rlogs; batch: the batch engine "
                      "(same results, faster, NO rlogs)")
  p.add_argument("--no-traces", action="store_true", help="do not write traces.parquet")
  p.add_argument("--seed", type=SEED, default=0)
  p.add_argument("--out", type=Path, default=Path("out/sim"))
  p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the HTML report")
  return p


def _vehicle_value(n: int, key: str, value):
  """A --vehicles entry's value, checked like the command-line option it stands for."""
  where = f"--vehicles: follower {n}: {key}"
  if key == "planner":
    if value not in PLANNERS:
      raise ValueError(f"{where}: {value!r}; choose one of {', '.join(PLANNERS)}")
  elif key == "preset":
    if value not in PRESETS:
      raise ValueError(f"{where}: {value!r}; choose one of {', '.join(PRESETS)}")
  elif key == "params":
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
      raise ValueError(f"{where}: expected an object of CarParams fields, e.g. {{\"computeGbScale\": 5}}")
  else:
    value = {"actuator_strength": STRENGTH, "actuator_lag": LAG, "actuator_delay": DELAY}[key].check(value, where)
  return value


def param_file(path: Path | None) -> dict:
  """--param-file: a JSON object of CarParams fields by dotted path ({} without the option)."""
  if path is None:
    return {}
  try:
    data = json.loads(path.read_text())
  except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
    raise ValueError(f"--param-file {path}: {getattr(e, 'strerror', None) or e}") from None
  if not isinstance(data, dict) or not all(isinstance(k, str) for k in data):
    raise ValueError(f"--param-file {path}: expected a JSON object of CarParams fields, e.g. {{\"computeGbScale\": 5}}")
  return data


def vehicle_configs(a: argparse.Namespace) -> list[VehicleConfig]:
  base = {"planner": a.planner, "preset": a.preset, "params": {**param_file(a.param_file), **parse_overrides(a.param)},
          "actuator_strength": a.actuator_strength, "actuator_lag": a.actuator_lag,
          "actuator_delay": a.actuator_delay}
  per_vehicle = [{}] * a.followers
  if a.vehicles is not None:
    if a.vehicles.is_dir():
      raise ValueError(f"--vehicles {a.vehicles}: is a directory; expected a JSON file")
    try:
      per_vehicle = json.loads(a.vehicles.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
      raise ValueError(f"--vehicles {a.vehicles}: {getattr(e, 'strerror', None) or e}") from None
    if not isinstance(per_vehicle, list) or not all(isinstance(v, dict) for v in per_vehicle) or not per_vehicle:
      raise ValueError(f"--vehicles {a.vehicles}: expected a non-empty JSON list of objects, one per follower")
    if len(per_vehicle) > ENGINES[a.engine]:
      raise ValueError(f"--vehicles {a.vehicles}: {len(per_vehicle)} followers; the {a.engine} engine runs at "
                       f"most {ENGINES[a.engine]}")
  radar = RadarModel(a.radar_noise_dist, a.radar_noise_speed, a.radar_dropout)
  out = []
  for n, v in enumerate(per_vehicle, start=1):
    unknown = set(v) - VEHICLE_KEYS
    if unknown:
      raise ValueError(f"--vehicles: follower {n}: unknown keys {sorted(unknown)}; allowed {sorted(VEHICLE_KEYS)}")
    v = {k: _vehicle_value(n, k, val) for k, val in v.items()}
    s = {**base, **v, "params": {**base["params"], **v.get("params", {})}}
    cfg = VehicleConfig(s["planner"], s["preset"], s["params"],
                        ActuatorModel(s["actuator_strength"], s["actuator_lag"], s["actuator_delay"]), radar,
                        tuple(dict.fromkeys(a.sim_switch)))
    try:
      cfg.car_params()  # validate planner/preset/params now, with a clear error
    except (ValueError, KeyError, TypeError) as e:
      raise ValueError(f"follower {n}: {one_line(e)}" if a.vehicles is not None else one_line(e)) from None
    out.append(cfg)
  return out


def run_duration(a: argparse.Namespace, scenario) -> tuple[float, bool]:
  """(the longest the run may last, whether it stops once every follower has settled)."""
  if a.duration is not None:
    return a.duration, False
  if math.isinf(scenario.disturbance_end):
    return float(getattr(scenario, "default_duration_s", 120.0)), False
  return min(scenario.disturbance_end + SETTLE_TIMEOUT_S, MAX_DURATION_S), True


class ProgressBar:
  """A redrawn bar on a terminal; one line per 10% elsewhere (CI logs stay short)."""

  def __init__(self, label: str, stream=sys.stderr, width: int = 40):
    self.label, self.stream, self.width = label, stream, width
    self.t0 = time.monotonic()
    self.tty = stream.isatty()
    self.last_decile = -1

  def __call__(self, fraction: float) -> None:
    done = int(self.width * fraction)
    line = (f"{self.label} [{'#' * done}{'.' * (self.width - done)}] {fraction * 100:5.1f}% "
            f"{time.monotonic() - self.t0:5.1f} s")
    if self.tty:
      self.stream.write("\r" + line + ("\n" if fraction >= 1.0 else ""))
    elif int(fraction * 10) > self.last_decile:
      self.last_decile = int(fraction * 10)
      self.stream.write(line + "\n")
    self.stream.flush()


def scenario_config(name: str, scenario) -> dict:
  if name == "csv":
    return {"source": scenario.source, "duration_s": float(scenario.t[-1])}
  return {f.name: getattr(scenario, f.name) for f in fields(scenario)}


def run_batch_platoons(scenario, platoons: list[list[VehicleConfig]], duration: float, until_settled: bool,
                       seed: int = 0, mpc_solver: str = "auto", progress=None) -> list:
  """Platoons (each a list of follower configs) behind the same lead, as one batch in this process; a result
  per platoon as the lockstep engine would have run it: the batch engine always runs the whole `duration`, so
  an until-settled run is cut where lockstep's stop test would have ended it (asked every STOP_CHECK_TICKS
  on the traces so far)."""
  from tools.sim.batch import PlatoonMember
  from tools.sim.batch import simulate as batch_simulate
  try:
    results = batch_simulate([PlatoonMember(scenario, configs, seed=seed) for configs in platoons], duration,
                             traces=True, workers=1, mpc_solver=mpc_solver, progress=progress).traces
  except ValueError as e:   # a member the batch engine refuses
    raise ValueError(str(e).removeprefix("member 1: ") if len(platoons) == 1 else str(e)) from None
  return [cut_where_settled(r, scenario) if until_settled else r for r in results]


def cut_where_settled(result, scenario):
  """`result` up to the tick at which UntilSettled would have stopped a lockstep run."""
  from types import SimpleNamespace

  from tools.analysis.string_stability import UntilSettled
  stop = UntilSettled(scenario, DT_CTRL)
  n = len(result.t)
  for ticks in range(STOP_CHECK_TICKS, n + 1, STOP_CHECK_TICKS):
    so_far = SimpleNamespace(stacks=[SimpleNamespace(trace={k: f[k][:ticks] for k in ("gap", "v")})
                                     for f in result.followers])
    if stop(so_far, ticks):
      return replace(result, t=result.t[:ticks], lead_x=result.lead_x[:ticks], lead_v=result.lead_v[:ticks],
                     lead_a=result.lead_a[:ticks], followers=[{k: v[:ticks] for k, v in f.items()}
                                                              for f in result.followers],
                     disturbance_end=float(min(result.disturbance_end, ticks * DT_CTRL)))
  return result


def simulate(scenario_name: str, scenario, configs: list[VehicleConfig], out: Path, duration: float,
             until_settled: bool, seed: int = 0, mpc_solver: str = "auto", engine: str = "lockstep",
             plots: bool = True, logs: bool = True, traces: bool = False, progress=None):
  """One platoon run into the folder `out` (metrics.json, config.json, figures, report, rlogs with the
  lockstep engine, traces.parquet when `traces`): the work of `longpilot sim`, shared with `longpilot paper`.
  Returns (metrics, config, PlatoonResult)."""
  from tools.analysis.string_stability import UntilSettled
  t0 = time.monotonic()
  if engine == "batch":
    result = run_batch_platoons(scenario, [configs], duration, until_settled, seed, mpc_solver, progress)[0]
  else:
    platoon = Platoon(scenario, configs, duration, seed=seed, log_root=out if logs else None, mpc_solver=mpc_solver)
    result = platoon.run(progress, stop=UntilSettled(scenario, DT_CTRL) if until_settled else None,
                         stop_check_ticks=STOP_CHECK_TICKS)
  metrics, config = write_run(scenario_name, scenario, configs, out, result, duration, until_settled,
                              time.monotonic() - t0, seed, engine, plots, traces)
  return metrics, config, result


def write_run(scenario_name: str, scenario, configs: list[VehicleConfig], out: Path, result, duration: float,
              until_settled: bool, wall_s: float, seed: int = 0, engine: str = "lockstep", plots: bool = True,
              traces: bool = False) -> tuple[dict, dict]:
  """A finished run's outputs in `out` (metrics.json, config.json, figures and report when `plots`,
  traces.parquet when `traces`), whichever engine drove it in `wall_s` seconds. Returns (metrics, config)."""
  from tools.analysis.outputs import write_json
  from tools.analysis.report import write_report
  from tools.analysis.string_stability import platoon_metrics
  if traces:
    from tools.sim.traces import write_traces
    write_traces(result, out / "traces.parquet")
  metrics = platoon_metrics(result, scenario)
  driven = float(result.t[-1] + DT_CTRL)
  metrics["realtime_x"] = round(driven / wall_s, 2)
  early = until_settled and driven < duration - 1e-9
  metrics["stopped_early"] = ("collision" if metrics["collision"] else "settled") if early else None
  write_json(out / "metrics.json", metrics)
  config = {"scenario": scenario_name, "scenario_params": scenario_config(scenario_name, scenario),
            "duration_s": driven, "duration_mode": "until settled" if until_settled else "fixed",
            "max_duration_s": duration, "seed": seed, "engine": engine,
            "followers": [{"planner": c.planner, "preset": c.preset, "params": c.overrides,
                           "actuator": asdict(c.actuator), "radar": asdict(c.radar), "sim_switches": list(c.switches)}
                          for c in configs]}
  write_json(out / "config.json", config)
  if plots:
    from tools.analysis.plots import all_plots
    write_report(out, metrics, config, all_plots(result, out, metrics))
  return metrics, config


def prepare(a: argparse.Namespace):
  """Every check of the parsed options that needs more than argparse: (scenario, configs), or a
  ValueError / KeyError / TypeError whose first line says what is wrong."""
  if a.followers > ENGINES[a.engine]:
    raise ValueError(f"--followers {a.followers}: the {a.engine} engine runs at most {ENGINES[a.engine]}")
  if a.lead_csv is not None and a.scenario != "csv":
    raise ValueError("--lead-csv is only used with --scenario csv")
  params = parse_scenario_params(a.scenario, a.scenario_param)
  scenario = make_scenario(a.scenario, str(a.lead_csv) if a.lead_csv is not None else None, **params)
  configs = vehicle_configs(a)
  from tools.analysis.outputs import check_output_dir
  check_output_dir(a.out)
  return scenario, configs


def main(argv: list[str] | None = None) -> int:
  a = build_parser().parse_args(argv)
  from tools.analysis.outputs import run_in_atomic_dir
  try:
    scenario, configs = prepare(a)
  except (ValueError, KeyError, TypeError) as e:
    print(f"longpilot sim: {one_line(e)}", file=sys.stderr)
    return 2
  duration, until_settled = run_duration(a, scenario)
  label = (f"sim {a.scenario}, {len(configs)} followers, " +
           (f"until settled (at most {duration:.0f} s)" if until_settled else f"{duration:.0f} s"))
  code, done = run_in_atomic_dir("longpilot sim", a.out, "sim", lambda out: simulate(
    a.scenario, scenario, configs, out, duration, until_settled, a.seed, a.mpc_solver, a.engine,
    plots=not a.no_plots, traces=not a.no_traces, progress=ProgressBar(label)))
  if code:
    return code
  metrics, config, _ = done
  from tools.analysis.report import text_table
  print(text_table(metrics))
  if not a.no_plots:
    print(f"\nreport: {a.out / 'report.html'}")
  if a.engine == "lockstep":
    print(f"logs:   {a.out}/vehicle<i>/  (read with `longpilot logcat`)")
  print(f"ran {config['duration_s']:.0f} s of driving in {config['duration_s'] / metrics['realtime_x']:.1f} s "
        f"({metrics['realtime_x']:.1f}x real time)"
        + {"settled": ", stopped once every follower had settled", "collision": ", stopped 10 s after a collision",
           None: ""}[metrics["stopped_early"]])
  return 0
