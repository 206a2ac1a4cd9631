"""Messaging behaviour, run on both backends: ZMQ (real sockets) and the in-memory bus."""
import time

import pytest

from selfdrive.messaging import InMemoryContext, PubMaster, SubMaster, ZmqContext, new_message


class Clock:
  """Advances time for either backend: sets the in-memory clock, sleeps for ZMQ."""

  def __init__(self, ctx):
    self.ctx = ctx

  def advance(self, dt: float) -> None:
    if isinstance(self.ctx, InMemoryContext):
      self.ctx.set_time(self.ctx.now_ns() / 1e9 + dt)
    else:
      time.sleep(dt)


@pytest.fixture(params=["zmq", "memory"])
def ctx(request, prefix):
  if request.param == "zmq":
    return ZmqContext()
  return InMemoryContext(t_ns=1_000_000_000)


def _pair(ctx, pub, sub):
  pm = PubMaster(pub, context=ctx)
  sm = SubMaster(sub, context=ctx)
  if isinstance(ctx, ZmqContext):
    time.sleep(0.2)  # let the SUB finish connecting (ZMQ's slow joiner)
  return pm, sm


def _car_state(v):
  m = new_message("carState")
  m.carState.vEgo = v
  m.carState.cruiseState.enabled = True
  return m


def test_roundtrip_fields_and_updated(ctx):
  pm, sm = _pair(ctx, ["carState"], ["carState", "radarState"])
  pm.send("carState", _car_state(12.5))
  sm.update(200)
  assert sm.updated == {"carState": True, "radarState": False}
  assert sm["carState"].vEgo == pytest.approx(12.5)
  assert sm["carState"].cruiseState.enabled
  assert sm.logMonoTime["carState"] > 0
  sm.update(0)
  assert not sm.updated["carState"]
  assert sm["carState"].vEgo == pytest.approx(12.5)  # the latest message is kept


def test_default_data_before_first_message(ctx):
  _, sm = _pair(ctx, [], ["radarState"])
  assert sm["radarState"].leadOne.status is False
  assert not sm.alive["radarState"]


def test_alive_freq_ok_when_publisher_stops_and_returns(ctx):
  pm, sm = _pair(ctx, ["radarState"], ["radarState"])  # 20 Hz: dead after 0.5 s of silence
  clock = Clock(ctx)
  for _ in range(25):
    pm.send("radarState", new_message("radarState"))
    clock.advance(0.05)
    sm.update(0)
  assert sm.alive["radarState"] and sm.freq_ok["radarState"]
  for _ in range(12):
    clock.advance(0.05)
    sm.update(0)
  assert not sm.alive["radarState"] and not sm.freq_ok["radarState"]
  assert not sm.all_checks()
  for _ in range(25):
    pm.send("radarState", new_message("radarState"))
    clock.advance(0.05)
    sm.update(0)
  assert sm.alive["radarState"] and sm.freq_ok["radarState"]


def test_alive_false_within_ten_periods(ctx):
  pm, sm = _pair(ctx, ["radarState"], ["radarState"])
  clock = Clock(ctx)
  pm.send("radarState", new_message("radarState"))
  sm.update(100)
  assert sm.alive["radarState"]
  clock.advance(0.52)  # 10 periods of 50 ms, plus margin
  sm.update(0)
  assert not sm.alive["radarState"]


def test_wrong_rate_is_not_freq_ok(ctx):
  pm, sm = _pair(ctx, ["radarState"], ["radarState"])
  clock = Clock(ctx)
  for _ in range(12):  # 10 Hz instead of the table's 20 Hz
    pm.send("radarState", new_message("radarState"))
    clock.advance(0.1)
    sm.update(0)
  assert sm.alive["radarState"]
  assert not sm.freq_ok["radarState"]


def test_valid_flag_travels(ctx):
  pm, sm = _pair(ctx, ["carState"], ["carState"])
  m = _car_state(1.0)
  m.valid = False
  pm.send("carState", m)
  sm.update(200)
  assert sm.valid["carState"] is False
  assert not sm.all_valid()


def test_only_latest_of_a_burst_is_data(ctx):
  pm, sm = _pair(ctx, ["carState"], ["carState"])
  for v in range(5):
    pm.send("carState", _car_state(float(v)))
  time.sleep(0.05) if isinstance(ctx, ZmqContext) else None
  sm.update(200)
  assert sm["carState"].vEgo == 4.0
  assert sm.recv_count["carState"] == 5


@pytest.mark.parametrize("name", ["carStat", "radarstate", "longitudinalPlann"])
def test_unknown_service_lists_close_matches(ctx, name):
  with pytest.raises(KeyError, match="did you mean"):
    SubMaster([name], context=ctx)
  with pytest.raises(KeyError, match="did you mean"):
    PubMaster([name], context=ctx)
  with pytest.raises(KeyError):
    new_message(name)


def test_send_on_service_not_opened(ctx):
  pm = PubMaster(["carState"], context=ctx)
  with pytest.raises(KeyError, match="not created with service"):
    pm.send("radarState", new_message("radarState"))


def test_in_memory_stamps_log_time_from_its_clock():
  ctx = InMemoryContext(t_ns=0)
  pm, sm = _pair(ctx, ["carState"], ["carState"])
  ctx.set_time(3.25)
  pm.send("carState", _car_state(1.0))
  sm.update(0)
  assert sm.logMonoTime["carState"] == 3_250_000_000
  assert sm.rcv_time["carState"] == 3.25
