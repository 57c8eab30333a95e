"""Message conversions of hopper_control (needs ROS): estimator output -> HopState/HopEvent,
a hop closed at its apex -> Hop, controller command -> ActuatorCommand, the apex regulator's
action -> ApexRegulation."""

from __future__ import annotations

import math

from hopper_msgs.msg import ActuatorCommand, ApexRegulation, Hop, HopEvent, HopState
from hopper_ros.ros_conversions import EVENT_CODES

from .controller import Command, Regulation


def hop_state_msg(out, stamp, u: float) -> HopState:
    s = HopState()
    s.header.stamp = stamp
    s.header.frame_id = "world"
    s.domain = int(out.domain)
    s.domain_confidence = float(out.confidence)
    s.hop_index = int(out.hop_index)
    s.time_since_touchdown = float(out.time_since_touchdown)
    s.time_to_touchdown = float(out.time_to_touchdown)
    s.q = out.x[:3].tolist()
    s.qd = out.x[3:].tolist()
    s.foot_height = float(out.foot_height)
    s.ground_force = float(out.ground_force)
    s.hardstop_force = float(out.hardstop_force)
    s.energy = float(out.energy)
    s.actuator_force = float(u) if math.isfinite(u) else 0.0
    return s


def hop_event_msg(kind: str, before, after, state: HopState) -> HopEvent:
    e = HopEvent()
    e.header = state.header
    e.event = EVENT_CODES[kind]
    e.hop_index = state.hop_index
    e.domain_before = int(before)
    e.domain_after = int(after)
    e.state = state
    return e


def hop_msg(state: HopState, peak_force: float, mechanical_work: float) -> Hop:
    """The hop that ended at the apex of ``state``: its peak force [N] and work [J]."""
    m = Hop()
    m.header = state.header
    m.state = state
    m.peak_force = float(peak_force)
    m.mechanical_work = float(mechanical_work)
    return m


def command_msg(c: Command, stamp, seq: int) -> ActuatorCommand:
    """The controller's command, stamped with the sample it answers."""
    m = ActuatorCommand()
    m.header.stamp = stamp
    m.mode = ActuatorCommand.MODE_FORCE if c.enabled else ActuatorCommand.MODE_DISABLED
    m.source = int(c.source)
    m.sequence = seq
    m.force = c.force
    m.force_feedforward = c.feedforward
    m.force_feedback = c.feedback
    return m


def regulation_msg(r: Regulation, stamp, hop_index: int) -> ApexRegulation:
    m = ApexRegulation()
    m.header.stamp = stamp
    m.hop_index = int(hop_index)
    m.active = bool(r.active)
    m.apex_clearance = float(r.apex_clearance)
    m.target_clearance = float(r.target_clearance)
    m.integral_before = float(r.integral_before)
    m.integral = float(r.integral)
    m.stance_force_scale = float(r.scale)
    return m
