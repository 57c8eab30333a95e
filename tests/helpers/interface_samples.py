"""Deterministic sample values of every hopper_msgs interface, shared by both test processes."""

import math

from hopper_msgs.msg import ActuatorCommand, HopEvent, HopperParameters, HopState, PoincareReport
from hopper_msgs.srv import LoadTrajectory, Perturb, ResetSimulation


def hop_state(k: int = 0) -> HopState:
    m = HopState()
    m.header.stamp.sec = 12 + k
    m.header.stamp.nanosec = 345_000_000
    m.header.frame_id = "world"
    m.domain = HopState.DOMAIN_STANCE_FREE
    m.domain_confidence = 0.75
    m.hop_index = 7 + k
    m.time_since_touchdown = 0.0123
    m.q = [0.31, 0.02, -0.004]
    m.qd = [-1.5, 0.25, 2.0]
    m.foot_height = 0.0
    m.ground_force = 87.5
    m.hardstop_force = 0.0
    m.energy = 11.25
    m.actuator_force = -42.0
    return m


def samples() -> dict:
    """One message of each type, keyed by type name."""
    ev = HopEvent()
    ev.header.stamp.sec = 3
    ev.event = HopEvent.TOUCHDOWN
    ev.hop_index = 8
    ev.domain_before = HopState.DOMAIN_FLIGHT_LOCKED
    ev.domain_after = HopState.DOMAIN_STANCE_FREE
    ev.state = hop_state(1)

    cmd = ActuatorCommand()
    cmd.header.stamp.sec = 4
    cmd.mode = ActuatorCommand.MODE_FORCE
    cmd.source = ActuatorCommand.SOURCE_FEEDBACK
    cmd.sequence = 2**40 + 3
    cmd.force = 123.5
    cmd.force_feedforward = 120.0
    cmd.force_feedback = 3.5

    par = HopperParameters()
    par.model = "double"
    par.parameter_hash = "0123456789abcdef"
    par.source = "defaults"
    for i, name in enumerate(
        n
        for n in HopperParameters.get_fields_and_field_types()
        if n not in ("model", "parameter_hash", "source")
    ):
        setattr(par, name, 0.5 + i)

    rep = PoincareReport()
    rep.header.stamp.sec = 5
    rep.hop_index = 20
    rep.section_names = ["z_b", "y", "delta"]
    rep.section_state = [0.8, 0.0, 0.01]
    rep.fixed_point = [0.79, 0.0, 0.012]
    rep.jacobian = [0.5, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.3]
    rep.eigenvalues_real = [0.5, 0.2, 0.3]
    rep.eigenvalues_imag = [0.0, 0.1, -0.1]
    rep.max_modulus = math.hypot(0.5, 0.0)
    rep.estimate_valid = True
    rep.condition_number = 12.5
    rep.standard_error = 0.02
    rep.samples_used = 15
    rep.apex_height = 0.79
    rep.apex_clearance = 0.301
    rep.target_clearance = 0.3
    rep.apex_error = 0.001
    rep.energy = 30.5
    rep.energy_change = -0.01
    rep.peak_force = 132.6
    rep.mechanical_work = 1.5
    return {
        "HopState": hop_state(),
        "HopEvent": ev,
        "ActuatorCommand": cmd,
        "HopperParameters": par,
        "PoincareReport": rep,
    }


def requests() -> dict:
    r = ResetSimulation.Request(apex_clearance=0.25, parameter_file="/tmp/p.yaml")
    lt = LoadTrajectory.Request(path="/tmp/traj.npz")
    pt = Perturb.Request(dq=[0.01, 0.0, 0.0], dqd=[0.0, 0.1, 0.0])
    return {"ResetSimulation": r, "LoadTrajectory": lt, "Perturb": pt}


def answer(name: str, req):
    """The peer's deterministic answer to a request (checked by the test)."""
    if name == "ResetSimulation":
        return ResetSimulation.Response(success=True, message=f"reset {req.apex_clearance:.3f}")
    if name == "LoadTrajectory":
        return LoadTrajectory.Response(
            success=True, message=req.path, model="double", clearance=0.3, cost=42.0
        )
    return Perturb.Response(success=True, message=f"{sum(req.dq) + sum(req.dqd):.3f}")
