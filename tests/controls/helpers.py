from types import SimpleNamespace

from selfdrive.car.honda.interface import CarInterface


def car_state(v_ego, a_ego=0.0, enabled=True, cruise_speed=33.0):
  return SimpleNamespace(vEgo=v_ego, aEgo=a_ego, cruiseState=SimpleNamespace(enabled=enabled, speed=cruise_speed))


def lead(d_rel, v_lead, a_lead=0.0, status=True):
  return SimpleNamespace(dRel=d_rel, vLead=v_lead, aLeadK=a_lead, aLeadTau=1.5, status=status)


def cp(planner="linear", preset="default", **ov):
  return CarInterface.get_params(preset=preset, planner=planner, overrides=ov)
