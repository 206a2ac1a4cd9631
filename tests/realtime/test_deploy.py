"""Install onto a temporary root, run the unit's command there in sim mode, uninstall."""
import random
import shlex
import subprocess
from pathlib import Path

import pytest

from tools.lib.logreader import LogReader

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def test_install_run_uninstall(tmp_path, py_env):
  root = tmp_path / "root"
  p = subprocess.run(["bash", str(REPO / "tools/deploy/install.sh"), "--root", str(root), "--prefix", "/opt/longpilot",
                      "--log-root", str(tmp_path / "data")], capture_output=True, text=True, timeout=900)
  assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
  unit = (root / "etc/systemd/system/longpilot.service").read_text()
  exec_start = next(line.split("=", 1)[1] for line in unit.splitlines() if line.startswith("ExecStart="))
  assert "manager --device" in exec_start and "can_up.sh" in unit
  can_up = (root / "opt/longpilot/tools/deploy/can_up.sh").read_text()
  assert "bitrate" in can_up and "500000" in can_up
  # the unit's command, relocated into the root, in sim mode
  argv = shlex.split(exec_start.replace("/opt/longpilot", str(root / "opt/longpilot")))
  argv[argv.index("--device")] = "--sim"
  argv += ["--duration", "12", "--interface", "udp_multicast", "--udp-port", str(random.randrange(46000, 60000, 10))]
  env = {k: v for k, v in py_env.items() if k != "PYTHONPATH"}   # the installed copy, not this checkout
  run = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=env, cwd=root / "opt/longpilot")
  assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
  assert str(root / "opt/longpilot") in subprocess.run(
    [str(root / "opt/longpilot/.venv/bin/python"), "-c", "import selfdrive; print(selfdrive.__file__)"],
    capture_output=True, text=True, env=env, cwd=tmp_path).stdout
  routes = list((tmp_path / "data").glob("*--0"))
  assert routes
  kinds = {e.which() for e in LogReader(routes[0])}
  assert {"carState", "controlsState", "simState"} <= kinds
  subprocess.run(["bash", str(REPO / "tools/deploy/uninstall.sh"), "--root", str(root)], check=True,
                 capture_output=True)
  assert not (root / "opt/longpilot").exists() and not (root / "etc/systemd/system/longpilot.service").exists()
