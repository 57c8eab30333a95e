"""Message conversions of the simulator node: the true state -> hopper_msgs/HopState."""

from __future__ import annotations

from hopper_msgs.msg import HopState

from .sim_core import Truth


def truth_msg(truth: Truth, stamp) -> HopState:
    s = HopState()
    s.header.stamp = stamp
    s.header.frame_id = "world"
    s.domain = truth.domain
    s.domain_confidence = 1.0
    s.hop_index = truth.hop_index
    s.time_since_touchdown = truth.time_since_touchdown
    s.q = truth.x[:3].tolist()
    s.qd = truth.x[3:].tolist()
    s.foot_height = truth.foot_height
    s.ground_force = truth.ground_force
    s.hardstop_force = truth.hardstop_force
    s.energy = truth.energy
    s.actuator_force = truth.force
    return s
