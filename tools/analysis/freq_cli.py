"""`longpilot freq`: the platoon's frequency response (tools/analysis/freq.py): the lead's speed sine-swept, each
follower's speed fitted against its leader's (gain, phase) beside the planner-only |G| and the linearised
closed-loop model.

  longpilot freq --planner linear --param plannerParams.linearVariant=paper --out out/freq
  longpilot freq --freqs 0.01,0.02,0.05,0.1,0.2 --actuator-strength 0.7 --followers 3 --out out/freq_weak

Writes OUT/freq.json ({"frequencies_hz", "followers": [{"gain", "phase_deg"}], "planner_only_gain",
"closed_loop_model_gain", ...}) and OUT/bode.png. The closed-loop model describes the linear planner's paper
variant with PI (see freq.py); for other planners or the fork variant it is null, with the reason in
"model_note". Bad input is one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from selfdrive.car.car_helpers import parse_overrides
from selfdrive.car.honda.values import PRESETS
from tools.sim.cli import STRENGTH, Bounded, OneLineParser, one_line

DEFAULT_FREQS = "0.01,0.02,0.05,0.1,0.2"
MAX_FREQ_HZ = 1.0
MIN_FREQ_HZ = 0.005


def freqs_type(text: str) -> list[float]:
  try:
    vals = [float(x) for x in text.split(",")]
  except ValueError:
    raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated frequencies in Hz") from None
  if any(not MIN_FREQ_HZ <= f <= MAX_FREQ_HZ for f in vals) or len(set(vals)) != len(vals):
    raise argparse.ArgumentTypeError(f"{text!r}: expected distinct frequencies in "
                                     f"[{MIN_FREQ_HZ:g}, {MAX_FREQ_HZ:g}] Hz")
  return sorted(vals)


def build_parser() -> argparse.ArgumentParser:
  p = OneLineParser(prog="longpilot freq", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--planner", choices=["linear", "mpc", "idm"], default="linear")
  p.add_argument("--preset", choices=list(PRESETS), default="default")
  p.add_argument("--param", action="append", default=[], metavar="FIELD=VALUE", help="CarParams override")
  p.add_argument("--followers", type=Bounded(1, 100, integer=True), default=1)
  p.add_argument("--actuator-strength", type=STRENGTH, default=1.0)
  p.add_argument("--freqs", type=freqs_type, default=freqs_type(DEFAULT_FREQS), metavar="f1,f2,...",
                 help=f"Hz (default {DEFAULT_FREQS})")
  p.add_argument("--workers", type=Bounded(1, 1024, integer=True), default=None)
  p.add_argument("--out", type=Path, default=Path("out/freq"))
  return p


def model_for(cfg, strength: float):
  """(LinearLoop with the stack's timing or None, note)."""
  from tools.analysis.freq import LinearLoop, stack_delays
  CP = cfg.car_params()
  if cfg.planner != "linear":
    return None, f"no closed-form model for the {cfg.planner} planner"
  if str(CP.plannerParams.linearVariant) != "paper":
    return None, ("the fork variant is not linear at equilibrium (1/3 of the slope behind s_des): "
                  "use plannerParams.linearVariant=paper")
  note = "linear planner (paper) + PI, K = strength c / S, the stack's timing"
  return LinearLoop.from_car_params(CP, strength, delays=stack_delays()), note


def run(cfg, followers: int, freqs: list[float], workers: int | None, strength: float) -> dict:
  from tools.analysis.freq import LinearLoop, amplitude, planner_only_gain, simulate_response
  sim = simulate_response([cfg] * followers, freqs, workers)
  loop, note = model_for(cfg, strength)
  CP = cfg.car_params()
  k_loop = LinearLoop.from_car_params(CP, strength)
  out = {"frequencies_hz": freqs, "amplitudes_mps": [amplitude(f) for f in freqs],
         "followers": [{"gain": [r["gain"][i] for r in sim], "phase_deg": [r["phase_deg"][i] for r in sim]}
                       for i in range(followers)],
         "planner_only_gain": [float(g) for g in planner_only_gain(freqs, k_loop.k, k_loop.tau)],
         "closed_loop_model_gain": None, "closed_loop_model_phase_deg": None,
         "closed_loop_model_gain_no_timing": None, "model_note": note,
         "planner": cfg.planner, "preset": cfg.preset, "params": cfg.overrides,
         "collision": any(r["collision"] for r in sim)}
  if loop is not None:
    out.update({"closed_loop_model_gain": [float(g) for g in loop.gain(freqs)],
                "closed_loop_model_phase_deg": [float(p) for p in loop.phase_deg(freqs)],
                "closed_loop_model_gain_no_timing": [float(g) for g in k_loop.gain(freqs)],
                "model": {"k_per_s": loop.k, "tau_s": loop.tau, "kp": loop.kp, "ki": loop.ki, "K": loop.K,
                          "delays": loop.delays}})
  return out


def bode(result: dict, path: Path) -> Path:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import numpy as np

  from tools.analysis.freq import LinearLoop, planner_only_gain
  f = np.asarray(result["frequencies_hz"])
  fine = np.logspace(np.log10(f.min() / 1.5), np.log10(f.max() * 1.5), 200)
  fig, (ag, ap) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
  for i, fl in enumerate(result["followers"], start=1):
    ag.semilogx(f, fl["gain"], "o", label=f"follower {i} (simulated)")
    ap.semilogx(f, fl["phase_deg"], "o")
  m = result.get("model")
  if m:
    loop = LinearLoop(m["k_per_s"], m["tau_s"], m["kp"], m["ki"], m["K"], m["delays"])
    ag.semilogx(fine, loop.gain(fine), "k-", label="linearised closed loop")
    ap.semilogx(fine, loop.phase_deg(fine), "k-")
    ag.semilogx(fine, planner_only_gain(fine, m["k_per_s"], m["tau_s"]), "g--", label="planner only |G|")
  else:
    ag.semilogx(f, result["planner_only_gain"], "g--", label="planner only |G|")
  ag.axhline(1.0, color="gray", linewidth=0.8)
  ag.set_ylabel("|V_i / V_(i-1)|")
  ap.set_ylabel("phase (deg)")
  ap.set_xlabel("frequency (Hz)")
  ag.legend(fontsize=8)
  ag.set_title(f"{result['planner']} planner, preset {result['preset']}", fontsize=9)
  from tools.sweep.report import save_figure
  return save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
  a = build_parser().parse_args(argv)
  from tools.analysis.outputs import check_output_dir, run_in_atomic_dir, write_json
  from tools.sim.lockstep import VehicleConfig
  from tools.sim.simulated_civic import ActuatorModel
  try:
    cfg = VehicleConfig(a.planner, a.preset, parse_overrides(a.param), ActuatorModel(a.actuator_strength))
    cfg.car_params()
    check_output_dir(a.out)
  except (ValueError, KeyError, TypeError) as e:
    print(f"longpilot freq: {one_line(e)}", file=sys.stderr)
    return 2

  def work(out: Path) -> dict:
    result = run(cfg, a.followers, a.freqs, a.workers, a.actuator_strength)
    write_json(out / "freq.json", result)
    bode(result, out / "bode.png")
    return result
  code, result = run_in_atomic_dir("longpilot freq", a.out, "freq", work)
  if code:
    return code
  model = result["closed_loop_model_gain"]
  print("f (Hz)   " + "  ".join(f"gain {i + 1}" for i in range(a.followers)) + "  planner-only  model")
  for n, f in enumerate(a.freqs):
    sims = "  ".join(f"{fl['gain'][n]:6.3f}" for fl in result["followers"])
    print(f"{f:<8g} {sims}  {result['planner_only_gain'][n]:12.3f}  " + (f"{model[n]:.3f}" if model else "-"))
  print(f"freq.json: {a.out / 'freq.json'}; Bode plot: {a.out / 'bode.png'}")
  return 0
