"""Message conversions of the simulator node: the true state -> hopper_msgs/HopState, a true
event -> hopper_msgs/HopEvent."""

from __future__ import annotations

from hopper_msgs.msg import HopEvent, HopState
from hopper_ros.node_util import time_msg
from hopper_ros.ros_conversions import EVENT_CODES

from .sim_core import Truth


def truth_msg(truth: Truth, stamp) -> HopState:
    s = HopState()
    s.header.stamp = stamp
    s.header.frame_id = "world"
    s.domain = truth.domain
    s.domain_confidence = 1.0
    s.hop_index = truth.hop_index
    s.time_since_touchdown = truth.time_since_touchdown
    s.time_to_touchdown = float("nan")
    s.q = truth.x[:3].tolist()
    s.qd = truth.x[3:].tolist()
    s.foot_height = truth.foot_height
    s.ground_force = truth.ground_force
    s.hardstop_force = truth.hardstop_force
    s.energy = truth.energy
    s.actuator_force = truth.force
    return s


def true_event_msg(event, model, epoch: float = 0.0) -> HopEvent:
    """A true event of the simulator (its exact time and state after it), stamped
    ``epoch`` [s] + its simulated time."""
    x = event.x_plus
    e = HopEvent()
    e.header.stamp = time_msg(epoch + event.t)
    e.header.frame_id = "world"
    e.event = EVENT_CODES[event.kind]
    e.hop_index = event.hop
    e.domain_before, e.domain_after = int(event.domain_before), int(event.domain_after)
    s = e.state
    s.header = e.header
    s.domain = int(event.domain_after)
    s.domain_confidence = 1.0
    s.hop_index = event.hop
    s.q, s.qd = x[:3].tolist(), x[3:].tolist()
    s.time_to_touchdown = float("nan")
    s.foot_height = max(0.0, model.foot_height(x[:3]))
    s.energy = model.total_energy(x)
    return e
