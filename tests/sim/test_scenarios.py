"""Scenario parameters: every one settable, range-checked, listed; phases; recorded-lead CSV validation."""
import math
from dataclasses import fields

import pytest

from tools.sim.scenarios import (
  MAX_SPEED_MPS,
  SCENARIOS,
  Oscillation,
  RecordedLead,
  make_scenario,
  param_specs,
  params_help,
  parse_scenario_params,
)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_parameter_is_settable_and_listed(name):
  cls = SCENARIOS[name]
  help_text = params_help()
  for f in fields(cls):
    spec = f.metadata
    assert {"unit", "lo", "hi", "doc"} <= set(spec), f.name
    assert f"{f.name}=" in help_text
    # a value inside the range, away from the default, reaches the scenario
    value = f.default * 0.9 if f.default else (spec["hi"] - spec["lo"]) / 10
    try:
      sc = make_scenario(name, **parse_scenario_params(name, [f"{f.name}={value!r}"]))
    except ValueError as e:   # a cross-field rule (e.g. v_high > v_low) may refuse this combination: say so
      assert f.name in str(e) or "must" in str(e), e
      continue
    assert getattr(sc, f.name) == pytest.approx(value)


@pytest.mark.parametrize("item,match", [
  ("v_high=abc", "v_high='abc': expected a number in m/s"),
  ("v_high=nan", "v_high=nan is out of range"),
  ("v_high=inf", "v_high=inf is out of range"),
  ("v_high=80", f"expected [0, {MAX_SPEED_MPS:g}] m/s"),
  ("accel=0", "accel=0 is out of range; expected (0, 10] m/s^2"),
  ("accel=-1", "accel=-1 is out of range"),
  ("hold_s=-1", "hold_s=-1 is out of range"),
  ("v_high=20", "v_high (20) must be above v_low (25)"),
  ("zigzag=1", "not a parameter of scenario 'oscillation'; its parameters: v_low, v_high"),
  ("v_high", "expected NAME=VALUE"),
])
def test_bad_scenario_params_are_one_clear_line(item, match):
  with pytest.raises(ValueError, match=None) as e:
    make_scenario("oscillation", **parse_scenario_params("oscillation", [item]))
  assert match in str(e.value) and "\n" not in str(e.value)


def test_cross_field_rules():
  with pytest.raises(ValueError, match="v1 must differ from v0"):
    make_scenario("step", v0=20.0, v1=20.0)
  with pytest.raises(ValueError, match="must stay within 0..70"):
    make_scenario("sine", v0=5.0, amplitude=10.0)
  with pytest.raises(ValueError, match="unknown scenario"):
    make_scenario("zigzag")
  with pytest.raises(ValueError, match="needs --lead-csv"):
    make_scenario("csv")
  assert make_scenario("stop-and-go").speed(32.0) == 0.0   # stopped at 30 s, pulls away at 35 s


def test_phases_and_disturbance_end():
  osc = make_scenario("oscillation", v_high=32.0, accel=1.0, hold_s=5.0)
  assert [(p.name, p.direction, p.t_begin_s) for p in osc.phases] == [("acceleration", 1, 20.0),
                                                                        ("deceleration", -1, 32.0)]
  assert osc.disturbance_end == pytest.approx(32.0 + 7.0 / 0.5)
  step = make_scenario("step")
  assert [(p.name, p.direction) for p in step.phases] == [("deceleration", -1)]
  sine = make_scenario("sine", frequency_hz=0.1)
  assert [p.t_begin_s for p in sine.phases[:4]] == pytest.approx([20.0, 22.5, 27.5, 32.5])
  assert math.isinf(sine.disturbance_end)
  assert [p.direction for p in make_scenario("stop-and-go").phases] == [-1, 1]


def test_csv_params():
  assert param_specs("csv")["speed_col"]["default"] == "Speed1"
  with pytest.raises(ValueError, match="unknown parameters"):
    make_scenario("csv", "x.csv", v0=3)


@pytest.mark.parametrize("text,match", [
  ("Time,Speed1\n0,1\n", "fewer than two rows"),
  ("a,b\n1,2\n", "no header row"),
  ("Time,Speed1\n0,1\n1,x\n", "not a number"),
  ("Time,Speed1\n0,1\n0,2\n", "not strictly increasing"),
  ("Time,Speed1\n0,1\n1,-2\n", "not a plausible speed"),
  ("Time,Speed1\n0,1\nnan,2\n2,3\n", "Time 'nan' is not a finite number"),
  ("Time,Speed1\n0,1\ninf,2\n", "is not a finite number"),
  ("Time,Speed1\n0,1\n1,1e9\n", "Speed1 '1e9' is not a plausible speed (expected 0..70 m/s"),
  ("Time,Speed1\n0,1\n1,nan\n", "is not a plausible speed"),
  ("Time,Speed1\n0,1\n1e9,2\n", "the recording spans 1e+09 s; at most 3600 s"),
])
def test_bad_lead_csv_errors(tmp_path, text, match):
  p = tmp_path / "lead.csv"
  p.write_text(text)
  with pytest.raises(ValueError) as e:
    RecordedLead.from_csv(p)
  assert match in str(e.value) and "\n" not in str(e.value)


def test_lead_csv_not_a_file(tmp_path):
  with pytest.raises(ValueError, match="is a directory; expected a CSV file"):
    RecordedLead.from_csv(tmp_path)
  with pytest.raises(ValueError, match="No such file"):
    RecordedLead.from_csv(tmp_path / "missing.csv")
  (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81" * 10)
  with pytest.raises(ValueError, match="not a text CSV"):
    RecordedLead.from_csv(tmp_path / "bin.csv")


def test_openacc_header_rows_and_empty_cells(tmp_path):
  p = tmp_path / "lead.csv"
  p.write_text("Date,x\nVehicle_order,a,b\nTime,Speed1,Speed2\n0,20,19\n0.1,,19\n0.2,20.5,19\n")
  lead = RecordedLead.from_csv(p)
  assert list(lead.t) == pytest.approx([0.0, 0.2]) and lead.disturbance_end == pytest.approx(0.2)
  second = make_scenario("csv", str(p), speed_col="Speed2")
  assert second.speed(0.1) == pytest.approx(19.0)


def test_default_oscillation_is_the_papers():
  osc = Oscillation()
  assert osc.breakpoints == ([0.0, 20.0, 30.0, 45.0, 55.0], [25.0, 25.0, 30.0, 30.0, 25.0])
