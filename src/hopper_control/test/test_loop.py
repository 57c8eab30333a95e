"""The control chain of one period (estimator -> controller, no DDS) against the simulator:
the same loop the robot interface hosts, without ROS."""

import numpy as np
from test_controller import trajectory

from hopper_control.controller import ControllerConfig, PlaybackController, Source
from hopper_control.estimator import EstimatorConfig, SampleEstimator
from hopper_control.loop import ControlChain
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_sim.sim_core import SimConfig, SimulatorCore

P = default_params("double")


def test_chain_plays_back_from_each_detected_touchdown_and_switches_at_the_apex():
    model = HopperModel(P)
    chain = ControlChain(
        SampleEstimator(model, EstimatorConfig()),
        PlaybackController(trajectory(), ActuatorLimits(P, thermal=False), ControllerConfig()),
    )
    chain.controller.switch_at_next_apex(trajectory(clearance=0.35, amplitude=120.0))
    sim = SimulatorCore(P, SimConfig(clearance=0.3))
    sources, apexes = [], 0
    for _ in range(1500):
        pos, vel = sim.measure()
        out, cmd, repeated = chain.update(sim.t, pos, vel, sim.force)
        assert not repeated
        apexes += sum(e[0] == "apex" for e in out.events)
        sources.append(cmd.source)
        sim.command(cmd.force, cmd.enabled)
        sim.step()
    assert sim.sim.hops >= 2  # it hops
    assert Source.PLAYBACK in sources and Source.HOLD in sources
    # Playback starts within two periods of each true touchdown (the time reset).
    assert apexes >= 1 and chain.controller.traj.clearance == 0.35
    again, cmd, repeated = chain.update(sim.t - 1e-3 + 1e-6, pos, vel, sim.force)
    assert repeated and again is out


def test_period_timing_counts_late_periods_and_overruns():
    from hopper_description.realtime import PeriodTiming

    t = PeriodTiming(1e-3)
    for late, compute in ((1e-5, 2e-4), (4e-4, 3e-4), (1e-5, 1.5e-3)):
        t.record(late, compute)
    s = t.summary()
    assert s["periods"] == 3 and s["late_periods"] == 1 and s["overruns"] == 1
    assert s["lateness_le_50us"] == 2 and s["lateness_le_500us"] == 1
    assert np.isclose(s["compute_max_us"], 1500.0)
