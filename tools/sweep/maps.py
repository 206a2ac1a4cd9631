"""Preset sweeps for the string-stability maps the paper's argument needs (`longpilot sweep --map NAME`).

- ktau-ideal / ktau-default: the linear planner's (k, tau) (plannerParams.linearVariant=paper, the paper's pure
  law, k constant over speed) with an ideal and with the default low-level controller. The planner alone is
  string stable iff 0 <= k tau <= 2 (REFERENCE §1); the report draws that boundary over the map.
  "Ideal" is the closest the stack gets to a controller that makes v_ego follow v_pid exactly: P only
  (preset p_only, so no integrator overshoot) at 5 k_p0 on the perfect actuator (S = c), so the speed error
  decays with a time constant of about 1 / (5 k_p0) = 0.3..0.17 s against the planner's 1 / k = 1..10 s.
- s-kp: the controller's (S, k_p scale) for the linear planner + PI on the paper's oscillation: the weak/strong
  actuator and P-gain experiments of the paper as one map.
Any option given with --map adds to or overrides the preset (e.g. --followers 3, --duration 80).
"""
from __future__ import annotations

from dataclasses import dataclass, field

K_VALUES = [0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0, 1.3]               # 1/s
TAU_VALUES = [0.5, 0.8, 1.1, 1.4, 1.7, 2.0, 2.5, 3.0]             # s
IDEAL_CONTROLLER = {"preset": "p_only", "kp_scale": 5.0}


@dataclass(frozen=True)
class Map:
  doc: str
  fixed: dict
  grid: dict
  extra: dict = field(default_factory=dict)

  def definition(self) -> dict:
    return {"scenario": "oscillation", "followers": 5, "metrics": "stream", "fixed": dict(self.fixed),
            "grid": {k: list(v) for k, v in self.grid.items()}, **self.extra}


KTAU_GRID = {"linear_k": K_VALUES, "plannerParams.linearTimeHeadway": TAU_VALUES}
PAPER_LINEAR = {"planner": "linear", "plannerParams.linearVariant": "paper"}
MAPS = {
  "ktau-ideal": Map("linear planner (k, tau), paper variant, ideal low-level controller (P only, 5 k_p0, S = c)",
                    {**PAPER_LINEAR, **IDEAL_CONTROLLER}, KTAU_GRID),
  "ktau-default": Map("linear planner (k, tau), paper variant, the default PI controller (Civic defaults, S = 3)",
                      dict(PAPER_LINEAR), KTAU_GRID),
  "s-kp": Map("controller (S, k_p scale): linear planner + PI, the fork's planner as the authors ran it",
              {"planner": "linear"}, {"computeGbScale": [2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0],
                                      "kp_scale": [0.5, 0.75, 1.0, 1.5, 2.0, 3.0]}),
}
