"""`longpilot <subcommand>`: one entry point; each subcommand lives in its own module."""
from __future__ import annotations

import importlib
import sys

# name -> (module with main(argv) -> int, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
  "sim": ("tools.sim.cli", "run the simulated platoon (lockstep, full CAN path) and write a report"),
  "sweep": ("tools.sweep.cli", "many platoon configs (grids, random samples) on the batch engine, locally or on Dask"),
  "tune": ("tools.tune.cli", "the paper's section 5: scale the PI(F) gains until the platoon is string stable"),
  "freq": ("tools.analysis.freq_cli", "frequency response: sine-swept lead, fitted gain/phase vs the linearised model"),
  "paper": ("tools.analysis.paper", "reproduce the paper's six experiments and judge each claim against the numbers"),
  "manager": ("selfdrive.manager.manager", "run the real-time stack: --sim (simulated Civic) or --device (SocketCAN)"),
  "loggerd": ("selfdrive.loggerd.loggerd", "record every logged service to rlog segments"),
  "logcat": ("tools.lib.logcat", "print the events of an rlog file, segment or route"),
  "replay": ("tools.replay.cli", "recorded drives: export, plot, fit-actuator, process replay, redrive, play"),
  "realdata": ("tools.realdata.cli", "real ACC platoons (OpenACC): string stability, calibrated models, our stack"),
}


def usage() -> str:
  width = max(map(len, SUBCOMMANDS))
  lines = ["usage: longpilot <subcommand> [options]", "", "subcommands:"]
  lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
  lines += ["", "`longpilot <subcommand> --help` shows a subcommand's options."]
  return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
  argv = list(sys.argv[1:] if argv is None else argv)
  if not argv or argv[0] in ("-h", "--help"):
    print(usage())
    return 0
  name, rest = argv[0], argv[1:]
  if name not in SUBCOMMANDS:
    import difflib
    close = difflib.get_close_matches(name, SUBCOMMANDS, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    print(f"longpilot: unknown subcommand {name!r}{hint}\n\n{usage()}", file=sys.stderr)
    return 2
  module = importlib.import_module(SUBCOMMANDS[name][0])
  return int(module.main(rest) or 0)


if __name__ == "__main__":
  raise SystemExit(main())
