"""Sim switches (tools/sim/switches.py): what each takes out of a run, on the real lockstep stack."""
import json

import numpy as np
import pytest

from tools.analysis.string_stability import platoon_metrics
from tools.sim.cli import main
from tools.sim.lockstep import Platoon, VehicleConfig
from tools.sim.scenarios import Oscillation
from tools.sim.switches import SWITCHES, check

SHORT = Oscillation(t_start=5.0, hold_s=8.0)


def test_no_plan_accel_limits_widens_what_controlsd_sees_and_nothing_else():
  base, wide = (Platoon(SHORT, [VehicleConfig(switches=sw)], 40.0).run() for sw in ((), ("no-plan-accel-limits",)))
  fb, fw = base.followers[0], wide.followers[0]
  planned = np.isfinite(fw["a_max"])
  assert np.all(fw["a_max"][planned] == 2.0) and np.all(fw["a_min"][planned] == -3.5)
  assert np.nanmax(fb["a_max"]) < 1.0          # the fork's own limits, as the plain run published them
  # the planner is untouched: until the first different command reaches the car, both runs are identical
  first = int(np.argmax(fb["accel_command"] != fw["accel_command"]))
  assert first > 100 and np.array_equal(fb["v_target"][:first], fw["v_target"][:first])
  # and Algorithm 1 is no longer held at the plan's a_max during the ramp
  lim_b = platoon_metrics(base, SHORT)["followers"][0]["limited_s"]["plan_accel_max"]
  lim_w = platoon_metrics(wide, SHORT)["followers"][0]["limited_s"]["plan_accel_max"]
  assert lim_b > 5.0 and lim_w < lim_b / 3


def test_switch_names_are_checked():
  assert check(["no-plan-accel-limits"]) == ("no-plan-accel-limits",)
  with pytest.raises(ValueError, match="unknown sim switch 'no-radar'; choose from no-plan-accel-limits"):
    check(["no-radar"])
  assert set(SWITCHES) == {"no-plan-accel-limits"}


def test_sim_switch_on_the_command_line(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    main(["--sim-switch", "bogus", "--out", str(tmp_path / "x")])
  assert e.value.code == 2 and "argument --sim-switch: invalid choice: 'bogus'" in capsys.readouterr().err
  out = tmp_path / "o"
  assert main(["--sim-switch", "no-plan-accel-limits", "--followers", "1", "--duration", "3", "--no-plots",
               "--out", str(out)]) == 0
  cfg = json.loads((out / "config.json").read_text())
  assert cfg["followers"][0]["sim_switches"] == ["no-plan-accel-limits"]
