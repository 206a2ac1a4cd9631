"""`longpilot tune`: the paper's §5 procedure (tools/tune/procedure.py): initial PI(F) gains from the car's
acceleration bound, then the smallest scale s on them that makes the platoon string stable (every follower's
amplification <= 1 on the paper's oscillation and on a sine test, steady-state oscillation amplitude below
0.05 m/s, no collision), every candidate s at once on the batch engine.

  longpilot tune --planner linear --out out/tune
  longpilot tune --planner mpc --actuator-strength 0.8 --actuator-lag 0.2 --out out/tune_weak
  longpilot tune --planner linear --from-drive out/drive/vehicle1 --out out/tune_car   # c from fit-actuator
  longpilot sim --engine batch --param-file out/tune/tuned.json --out out/check        # use the result

Writes OUT/tuned.json (the CarParams overrides of the tuned s, the file `longpilot sim --param-file` takes),
OUT/tune.json (setup, criteria, the whole curve: per s and test each follower's amplification and steady
amplitude), OUT/amplification_vs_s.png and OUT/report.html. Exit status 0 when some s meets every criterion;
1 when none in the search range does (tuned.json is then NOT written; tune.json names the best candidate);
2 for bad input (one line on stderr).
"""
from __future__ import annotations

import argparse
import html
import sys
from pathlib import Path

from selfdrive.car.car_helpers import parse_overrides
from selfdrive.car.honda.values import ACCEL_GB_BP, ACCEL_GB_V, PRESETS
from tools.sim.cli import DELAY, LAG, STRENGTH, Bounded, OneLineParser, one_line

# the Bosch command map's gb -> ACCEL_COMMAND slope on the gas side (2.0 m/s^2 at gb 0.6): a car with strength
# 1 turns gb into c = this many m/s^2, so a fitted c is strength c / C_BOSCH
C_BOSCH = (ACCEL_GB_V[2] - ACCEL_GB_V[1]) / (ACCEL_GB_BP[2] - ACCEL_GB_BP[1])


def _floats(text: str, n: int | None = None) -> list[float]:
  try:
    vals = [float(x) for x in text.split(",")]
  except ValueError:
    raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None
  if n is not None and len(vals) != n:
    raise argparse.ArgumentTypeError(f"{text!r}: expected {n} comma-separated numbers")
  return vals


def build_parser() -> argparse.ArgumentParser:
  p = OneLineParser(prog="longpilot tune", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--planner", choices=["linear", "mpc", "idm"], default="linear")
  p.add_argument("--preset", choices=list(PRESETS), default="default",
                 help="S and (PIF) k_f come from it; k_p, k_i are the procedure's")
  p.add_argument("--followers", type=Bounded(1, 100, integer=True), default=5)
  p.add_argument("--a-star", type=lambda t: _floats(t, 3), default=[1.0, 40.0, 0.5], metavar="A,V,B",
                 help="acceleration bound a*(v) = A (1 - v/V) + B m/s^2 (default 1.0,40,0.5: the paper's)")
  p.add_argument("--scales", type=_floats, default=None, metavar="s1,s2,...",
                 help="candidate scales (default 1, 1.25, .., 8)")
  p.add_argument("--actuator-strength", type=STRENGTH, default=None, help=f"{STRENGTH.range_text} (default 1)")
  p.add_argument("--actuator-lag", type=LAG, default=0.0, help=f"s, {LAG.range_text}")
  p.add_argument("--actuator-delay", type=DELAY, default=0.0, help=f"s, {DELAY.range_text}")
  p.add_argument("--from-drive", type=Path, default=None, metavar="ROUTE",
                 help="fit the car's gb2accel c from a recorded drive (`longpilot replay fit-actuator`): "
                      f"strength = c / {C_BOSCH:.3f}, delay = the fitted lag")
  p.add_argument("--sine-amplitude", type=Bounded(0.0, 5.0, "m/s", lo_open=True), default=1.0)
  p.add_argument("--sine-frequency", type=Bounded(0.0, 1.0, "Hz", lo_open=True), default=0.05)
  p.add_argument("--param", action="append", default=[], metavar="FIELD=VALUE",
                 help="further CarParams overrides (e.g. computeGbScale=4); not the gains the procedure sets")
  p.add_argument("--workers", type=Bounded(1, 1024, integer=True), default=None)
  p.add_argument("--out", type=Path, default=Path("out/tune"))
  return p


def setup_from_args(a: argparse.Namespace):
  from tools.tune.procedure import AStar, TuneSetup
  A, V, B = a.a_star
  if not (V > 0 and A >= 0 and B > 0 and A + B > 0):
    raise ValueError(f"--a-star {A:g},{V:g},{B:g}: expected A >= 0, V > 0 and B > 0 (a*(v) stays positive)")
  scales = tuple(a.scales) if a.scales is not None else None
  if scales is not None and (any(not 0 < s <= 100 for s in scales) or sorted(set(scales)) != list(scales)):
    raise ValueError(f"--scales {a.scales}: expected increasing distinct numbers in (0, 100]")
  params = parse_overrides(a.param)
  gains = {f"longitudinalTuning.{k}" for k in ("kpBP", "kpV", "kiBP", "kiV", "kf")}
  if gains & set(params):
    raise ValueError(f"--param {sorted(gains & set(params))[0]}: the procedure sets the gains; drop it")
  strength, delay = a.actuator_strength, a.actuator_delay
  fit = None
  if a.from_drive is not None:
    if a.actuator_strength is not None:
      raise ValueError("--from-drive fits the actuator strength: drop --actuator-strength")
    fit = fit_from_drive(a.from_drive)
    strength, delay = STRENGTH.check(fit.c / C_BOSCH, "--from-drive: fitted strength"), max(delay, fit.lag_s)
  setup = TuneSetup(a.planner, a.preset, a.followers, AStar(A, V, B), scales or TuneSetup.scales,
                    strength if strength is not None else 1.0, a.actuator_lag, delay, a.sine_amplitude,
                    a.sine_frequency, params=params)
  from tools.sim.batch.members import PlatoonMember, check_member
  for s in (setup.scales[0], setup.scales[-1]):   # the gains and the overrides build: one line otherwise
    for scenario, _ in setup.tests().values():
      check_member(1, PlatoonMember(scenario, setup.configs(s)[:1]))
  return setup, fit


def fit_from_drive(route: Path):
  from tools.lib.logreader import LogReader
  from tools.replay.export import acc_table
  from tools.replay.fit_actuator import fit_from_table
  try:
    table = acc_table(list(LogReader(str(route))))
  except (OSError, ValueError) as e:
    raise ValueError(f"--from-drive {route}: {one_line(e)}") from None
  if not len(table["t_s"]):
    raise ValueError(f"--from-drive {route}: no controlsState in this log: nothing to fit")
  try:
    return fit_from_table(table)
  except ValueError as e:
    raise ValueError(f"--from-drive {route}: {one_line(e)}") from None


def plot_curve(curve: list[dict], path: Path, tuned_s: float | None) -> Path:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots(figsize=(6.4, 4.2))
  s = [r["s"] for r in curve]
  for test in curve[0]["tests"]:
    ax.plot(s, [r["tests"][test]["max_amplification"] for r in curve], "o-", label=f"{test}: max amplification")
  ax.axhline(1.0, color="k", linestyle="--", linewidth=1)
  if tuned_s is not None:
    ax.axvline(tuned_s, color="g", linewidth=1.5, label=f"tuned s = {tuned_s:g}")
  ax.set_xlabel("gain scale s (k_p = s a*/2, k_i = k_p/10)")
  ax.set_ylabel("max amplification over followers")
  ax.legend(fontsize=8)
  from tools.sweep.report import save_figure
  return save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
  a = build_parser().parse_args(argv)
  from tools.analysis.outputs import run_in_atomic_dir, write_json
  try:
    setup, fit = setup_from_args(a)
    from tools.analysis.outputs import check_output_dir
    check_output_dir(a.out)
  except (ValueError, KeyError, TypeError) as e:
    print(f"longpilot tune: {one_line(e)}", file=sys.stderr)
    return 2
  from dataclasses import asdict

  from tools.tune.procedure import MAX_AMPLIFICATION, MAX_STEADY_AMPLITUDE_MPS, choose, evaluate, scales_text
  print(f"tune {setup.planner}: {len(setup.scales)} scales {scales_text(setup.scales)} x 2 tests x "
        f"{setup.followers} followers on the batch engine", file=sys.stderr)

  def work(out: Path) -> tuple:
    curve = evaluate(setup, a.workers)
    tuned, best = choose(curve)
    info = {"setup": {**asdict(setup), "scales": list(setup.scales)},
            "actuator_fit": fit.as_dict() if fit is not None else None,
            "criteria": {"max_amplification": MAX_AMPLIFICATION,
                         "max_steady_amplitude_mps": MAX_STEADY_AMPLITUDE_MPS,
                         "steady_amplitude": "half the peak-to-peak speed over the run's last 20 s (oscillation)",
                         "collision": False},
            "tuned_s": tuned["s"] if tuned else None, "best_s": best["s"] if best else None,
            "converged": tuned is not None, "curve": curve}
    write_json(out / "tune.json", info)
    if tuned:
      write_json(out / "tuned.json", {**setup.params, **tuned["gains"]})
    plot_curve(curve, out / "amplification_vs_s.png", tuned["s"] if tuned else None)
    (out / "report.html").write_text(_report(setup, tuned, best, curve))
    return tuned, best, curve
  code, done = run_in_atomic_dir("longpilot tune", a.out, "tune", work)
  if code:
    return code
  tuned, best, curve = done
  for r in curve:
    osc = r["tests"]["oscillation"]
    print(f"s {r['s']:5.2f}  max amplification osc {_f(osc['max_amplification'])} sine "
          f"{_f(r['tests']['sine']['max_amplification'])}  steady amplitude {_f(osc['max_steady_amplitude_mps'])} m/s"
          f"{'  collision' if r['collision'] else ''}{'  <- meets every criterion' if r is tuned else ''}")
  if tuned is None:
    print(f"no s in {scales_text(setup.scales)} meets every criterion; best: s = "
          f"{best['s'] if best else 'none'} (max amplification {_f(best['max_amplification']) if best else '-'}); "
          f"see {a.out / 'tune.json'}", file=sys.stderr)
    return 1
  g = tuned["gains"]
  print(f"tuned s = {tuned['s']:g}: k_p {g['longitudinalTuning.kpV']} k_i {g['longitudinalTuning.kiV']} over "
        f"{g['longitudinalTuning.kpBP']} m/s" + (f", k_f {g['longitudinalTuning.kf']:g}" if setup.planner != "linear"
                                                 else ""))
  print(f"tuned.json: {a.out / 'tuned.json'}  (longpilot sim --planner {setup.planner} --param-file ...)")
  return 0


def _f(x) -> str:
  return "  -  " if x is None else f"{x:.3f}"


def _report(setup, tuned, best, curve) -> str:
  verdict = (f"tuned s = {tuned['s']:g}: every criterion met" if tuned else
             f"no s meets every criterion; best s = {best['s'] if best else 'none'}")
  rows = "".join(f"<tr><td>{r['s']:g}</td><td>{_f(r['tests']['oscillation']['max_amplification'])}</td>"
                 f"<td>{_f(r['tests']['sine']['max_amplification'])}</td>"
                 f"<td>{_f(r['tests']['oscillation']['max_steady_amplitude_mps'])}</td>"
                 f"<td>{r['collision']}</td><td>{r['meets_criteria']}</td></tr>" for r in curve)
  return (f"<html><head><meta charset='utf-8'><title>longpilot tune</title></head><body>"
          f"<h1>Tune: {html.escape(setup.planner)}, {setup.followers} followers</h1><p>{html.escape(verdict)}</p>"
          f"<img src='amplification_vs_s.png'><table border=1><tr><th>s</th><th>osc max amp</th><th>sine max amp</th>"
          f"<th>steady amplitude m/s</th><th>collision</th><th>meets</th></tr>{rows}</table></body></html>\n")
