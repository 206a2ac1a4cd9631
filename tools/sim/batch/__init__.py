"""The batch engine: B platoons x M followers as arrays, every 10 ms, equal to the lockstep engine.

    from tools.sim.batch import PlatoonMember, simulate
    from tools.sim.lockstep import VehicleConfig
    from tools.sim.scenarios import make_scenario
    osc = make_scenario("oscillation")
    members = [PlatoonMember(osc, [VehicleConfig(overrides={"computeGbScale": s})] * 5) for s in (2.5, 3.0, 4.0)]
    res = simulate(members, duration_s=100.0)        # res.metrics[member][follower]["amplification"], ...

members.py (what a member is, its checks, stacked CarParams), engine.py (one chunk's tick), run.py (chunks over
worker processes, streaming metrics, traces on request). The tick reuses the lockstep's numeric code (the
planners, LongControl, card's and radard's filters, the Bosch gb mapping, the car's actuator and motion) on
arrays; tests/sim/test_batch.py holds it equal to the lockstep engine.
"""
from tools.sim.batch.members import PlatoonMember
from tools.sim.batch.run import BatchResult, simulate

__all__ = ["BatchResult", "PlatoonMember", "simulate"]
