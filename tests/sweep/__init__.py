from selfdrive.cli import main as _longpilot


def longpilot(*args) -> int:
  """`longpilot ARGS` in this process: its exit status (argparse's usage errors included)."""
  try:
    return _longpilot([str(a) for a in args])
  except SystemExit as e:
    return int(e.code)
