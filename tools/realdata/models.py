"""Follower models driven by a REAL leader: the engines the calibration fits.

An engine is a function of parameters -> the simulated follower behind a recorded leader:

    engine.simulate(theta (B, P), trace) -> (spacing (B, N) m, speed (B, N) m/s)

B parameter sets at once (a batch axis: multi-start screening and finite-difference Jacobians cost one
run), P = len(engine.params), N = the trace's samples. The follower starts at the measured spacing and
speed; the leader is the measured one: its speed drives the law, and its position is the follower's
measured path plus the measured spacing (x_lead = s_meas + int v_f,meas dt), so a model that reproduces
the follower's real speed reproduces its real spacing exactly, whatever the small bias between the
Doppler speeds and the GNSS spacing. Here: the linear ACC law with a first-order low-level response and
IDM, both calling the planner code the stack runs (paper_desired_speed, idm_accel) on arrays. The full
stack (batch and lockstep engines) lives in tools/realdata/stack.py and plugs in the same way.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from selfdrive.controls.lib.planners.idm import idm_accel
from selfdrive.controls.lib.planners.linear_acc import desired_distance, paper_desired_speed

A_FLOOR_MPS2 = -9.0   # m/s^2, tyre limit: IDM's braking term is unbounded as the gap closes
DRIFT_KNOT_S = 30.0   # s, knot spacing of the slow correction tying the leader's Doppler path to the GNSS spacing


@dataclass(frozen=True)
class Param:
  name: str            # the JSON key (unit in the name)
  lower: float
  upper: float
  typical: float       # a plausible value: one of the multi-start candidates
  log: bool = False    # candidates drawn log-uniformly (scale parameters)


@dataclass
class LeaderTrace:
  """One good stretch of one follower: the real leader that drives a model and the follower it is compared with."""
  t: np.ndarray          # s, from 0, uniform
  dt: float              # s
  v_lead: np.ndarray     # m/s, the real leader
  x_lead: np.ndarray     # m, the leader's rear bumper on the follower's path; the follower's front bumper is 0 at t=0
  spacing: np.ndarray    # m, measured, bumper to bumper
  speed: np.ndarray      # m/s, measured follower speed
  t0_abs: float = 0.0    # s, the recording's time of t[0]

  @classmethod
  def from_measured(cls, dt: float, v_lead: np.ndarray, v_follower: np.ndarray, spacing: np.ndarray,
                    t0_abs: float = 0.0, drift_knot_s: float = DRIFT_KNOT_S) -> LeaderTrace:
    """The leader's path from its Doppler speed, tied to the GNSS spacing: x_lead = int v_lead dt + d(t),
    d piecewise linear (knots every drift_knot_s) fitted by least squares to s_meas - int (v_lead - v_f) dt.
    So the leader moves as its speed says (smooth, no spacing noise fed into the law) and stays where the
    measured spacing puts it on average (the Doppler speeds' small bias does not accumulate)."""
    v_lead, v_follower, spacing = (np.asarray(a, float) for a in (v_lead, v_follower, spacing))
    n = len(v_lead)
    t = np.arange(n) * dt
    cum = lambda v: np.r_[0.0, np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)]  # noqa: E731
    x_l, x_f = cum(v_lead), cum(v_follower)
    drift = spacing - (x_l - x_f)
    knots = np.linspace(0.0, t[-1], max(int(np.ceil(t[-1] / drift_knot_s)), 1) + 1)
    basis = np.stack([np.interp(t, knots, np.eye(len(knots))[j]) for j in range(len(knots))], axis=1)
    coef = np.linalg.lstsq(basis, drift, rcond=None)[0]
    return cls(t, dt, v_lead, x_l + basis @ coef, spacing, v_follower, t0_abs)

  @property
  def duration_s(self) -> float:
    return float(self.t[-1] + self.dt)

  @property
  def speed_bias_mps(self) -> float:
    """Mean disagreement of the leader's Doppler speed with the GNSS path it implies (m/s)."""
    travelled = self.x_lead[-1] - self.x_lead[0]
    integral = float(np.sum(0.5 * (self.v_lead[1:] + self.v_lead[:-1]) * self.dt))
    return float((travelled - integral) / max(self.t[-1], self.dt))


class FollowerEngine(Protocol):
  name: str
  params: tuple[Param, ...]
  batched: bool          # True: simulate() takes many rows at about the cost of one (multi-start + batched FD)

  def simulate(self, theta: np.ndarray, trace: LeaderTrace) -> tuple[np.ndarray, np.ndarray]:
    """theta (B, P) -> (spacing (B, N) m, speed (B, N) m/s) behind trace's leader."""


def _integrate(trace: LeaderTrace, b: int, accel_step):
  """Run a follower over the trace; accel_step(s, v, v_lead) -> v_next for the batch (all (B,))."""
  n, dt = len(trace.t), trace.dt
  s_out, v_out = np.empty((b, n)), np.empty((b, n))
  v = np.full(b, float(trace.speed[0]))
  x = np.zeros(b)
  s_out[:, 0], v_out[:, 0] = trace.x_lead[0], v
  x_lead, v_lead = trace.x_lead, trace.v_lead
  for j in range(n - 1):
    v_next = accel_step(x_lead[j] - x, v, v_lead[j])
    x = x + 0.5 * dt * (v + v_next)
    v = v_next
    s_out[:, j + 1] = x_lead[j + 1] - x
    v_out[:, j + 1] = v
  return s_out, v_out


@dataclass
class LinearAccEngine:
  """The paper's linear ACC law on the leader's speed, v_target = v_lead + max(k (s - delta - tau v_lead), -R),
  followed by a first-order low-level response dv/dt = (v_target - v) / lag (exact discretisation), v >= 0.
  R = max_runaway_mps (default: no runaway limit; our planner's is 2.0 m/s)."""
  max_runaway_mps: float = np.inf
  name: str = "linear"
  batched: bool = True
  params: tuple[Param, ...] = (
    Param("k", 0.02, 2.0, 0.3, log=True),        # 1/s
    Param("tau_s", 0.0, 4.0, 1.5),
    Param("delta_m", 0.0, 25.0, 4.0),
    Param("lag_s", 0.05, 5.0, 0.5, log=True),
  )

  def simulate(self, theta: np.ndarray, trace: LeaderTrace) -> tuple[np.ndarray, np.ndarray]:
    theta = np.atleast_2d(np.asarray(theta, float))
    k, tau, delta, lag = theta.T
    alpha = 1.0 - np.exp(-trace.dt / lag)

    def step(s, v, v_lead):
      v_target = paper_desired_speed(s, v_lead, desired_distance(v_lead, delta, tau), k, self.max_runaway_mps)
      return np.maximum(v + alpha * (v_target - v), 0.0)
    return _integrate(trace, theta.shape[0], step)


@dataclass
class IdmEngine:
  """IDM (REFERENCE §1, our idm_accel) with a free-road exponent of 4, ballistic update, v >= 0,
  acceleration floored at A_FLOOR_MPS2."""
  exponent: float = 4.0
  name: str = "idm"
  batched: bool = True
  params: tuple[Param, ...] = (
    Param("a_mps2", 0.1, 5.0, 1.0, log=True),
    Param("b_mps2", 0.1, 8.0, 1.5, log=True),
    Param("s0_m", 0.1, 20.0, 2.0),
    Param("T_s", 0.0, 4.0, 1.5),
    Param("v0_mps", 1.0, 45.0, 30.0),
  )

  def simulate(self, theta: np.ndarray, trace: LeaderTrace) -> tuple[np.ndarray, np.ndarray]:
    theta = np.atleast_2d(np.asarray(theta, float))
    a_max, b, s0, T, v0 = theta.T
    dt = trace.dt

    def step(s, v, v_lead):
      a = np.maximum(idm_accel(v, v_lead, s, True, v0, a_max, b, s0, T, self.exponent), A_FLOOR_MPS2)
      return np.maximum(v + a * dt, 0.0)
    return _integrate(trace, theta.shape[0], step)


ENGINES = {"linear": LinearAccEngine, "idm": IdmEngine}
