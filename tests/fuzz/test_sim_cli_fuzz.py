"""Fuzz `longpilot sim`'s options (hypothesis; bounded, fast: validation only, no simulation runs; the
suite's CI profile and budget, tests/fuzz/conftest.py and budget.py).

Random values for every option, and random --scenario-param / --param / --vehicles contents: the parser
and the checks must either accept them (and then every number is finite and inside its documented range)
or refuse them with ONE line naming the problem and exit status 2, never an uncaught exception."""
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.fuzz.budget import examples
from tools.sim import cli
from tools.sim.scenarios import SCENARIOS, make_scenario, param_specs

NUMBER_TEXT = st.one_of(
  st.floats(allow_nan=True, allow_infinity=True).map(repr),
  st.integers(min_value=-10**30, max_value=10**30).map(str),
  st.sampled_from(["nan", "-inf", "1e400", "", " ", "abc", "0x10", "1_000", "٣", "1e-400", "-0"]),
)
NUMERIC_OPTIONS = ["--duration", "--actuator-strength", "--actuator-lag", "--actuator-delay", "--radar-noise-dist",
                   "--radar-noise-speed", "--radar-dropout", "--followers", "--seed"]
JSON_VALUES = st.recursive(st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True), st.integers(),
                                     st.text(max_size=8)),
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                                       max_size=3), max_leaves=8)
VEHICLE_ENTRY = st.dictionaries(st.sampled_from(sorted(cli.VEHICLE_KEYS) + ["planer", "x"]), JSON_VALUES, max_size=4)


def check(argv: list[str], capsys, tmp_path) -> None:
  argv = ["--followers", "1", *argv]   # a later --followers from the fuzzer wins; one follower keeps it fast
  try:
    a = cli.build_parser().parse_args(argv)
  except SystemExit as e:
    err = capsys.readouterr().err
    assert e.code == 2 and err.count("\n") == 1 and err.startswith("longpilot sim: "), (argv, err)
    return
  try:
    scenario, configs = cli.prepare(a)
  except (ValueError, KeyError, TypeError) as e:
    line = cli.one_line(e)
    assert line and "\n" not in line and "Traceback" not in line, (argv, line)
    return
  # accepted: everything is finite and inside its documented range
  for c in configs:
    for value, bound in ((c.actuator.strength, cli.STRENGTH), (c.actuator.lag_s, cli.LAG),
                         (c.actuator.delay_s, cli.DELAY), (c.radar.dropout, cli.PROBABILITY)):
      bound.check(value, "accepted value")
  assert 1 <= len(configs) <= cli.ENGINES["lockstep"]
  duration, _ = cli.run_duration(a, scenario)
  assert 0 < duration <= 3600 and math.isfinite(duration)


@settings(max_examples=examples(150))
@given(opts=st.lists(st.tuples(st.sampled_from(NUMERIC_OPTIONS), NUMBER_TEXT), max_size=4))
def test_numeric_options(opts, capsys, tmp_path):
  check([x for pair in opts for x in pair] + ["--out", str(tmp_path / "o")], capsys, tmp_path)


@settings(max_examples=examples(150))
@given(name=st.sampled_from(list(SCENARIOS)), data=st.data())
def test_scenario_params(name, data, capsys, tmp_path):
  keys = list(param_specs(name)) + ["zz", ""]
  items = data.draw(st.lists(st.tuples(st.sampled_from(keys), NUMBER_TEXT), max_size=4))
  argv = ["--scenario", name, "--out", str(tmp_path / "o")]
  for k, v in items:
    argv += ["--scenario-param", f"{k}={v}"]
  check(argv, capsys, tmp_path)
  try:   # an accepted scenario is a usable speed profile
    sc = make_scenario(name, **{k: float(v) for k, v in items if k in param_specs(name)})
  except (ValueError, OverflowError):
    return
  assert all(0.0 <= sc.speed(t) <= 70.0 for t in (0.0, 10.0, 30.0, 100.0, 1000.0))


@settings(max_examples=examples(100))
@given(entries=st.one_of(st.lists(VEHICLE_ENTRY, max_size=3), JSON_VALUES))
def test_vehicles_file(entries, capsys, tmp_path):
  path = tmp_path / "v.json"
  path.write_text(json.dumps(entries))
  check(["--vehicles", str(path), "--out", str(tmp_path / "o")], capsys, tmp_path)


@settings(max_examples=examples(100))
@given(field=st.sampled_from(["longitudinalTuning.kf", "longitudinalTuning.kpV", "computeGbScale", "gasMaxV",
                              "plannerParams.linearVariant", "plannerParams.mpcGrid", "plannerParams.linearKV",
                              "nonexistent", "longitudinalTuning", ""]),
       value=st.one_of(NUMBER_TEXT, JSON_VALUES.map(json.dumps)))
def test_car_params_overrides(field, value, capsys, tmp_path):
  check(["--param", f"{field}={value}", "--out", str(tmp_path / "o")], capsys, tmp_path)


@pytest.mark.parametrize("text", ["Time,Speed1\n" + "\n".join(f"{i},{v}" for i, v in enumerate(vals))
                                  for vals in (["nan", 1], [1, "inf"], [1, 1e9], [-1, 2], [20, 20, "1e-400"])])
def test_lead_csv_values(text, capsys, tmp_path):
  p = tmp_path / "lead.csv"
  p.write_text(text)
  check(["--scenario", "csv", "--lead-csv", str(p), "--out", str(tmp_path / "o")], capsys, tmp_path)
