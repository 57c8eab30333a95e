"""Conversions between the parameter set and hopper_msgs/HopperParameters (needs ROS)."""

from __future__ import annotations

from hopper_description.parameters import NAMES, HopperParams, params_from_dict
from hopper_msgs.msg import HopperParameters


def params_to_msg(p: HopperParams) -> HopperParameters:
    msg = HopperParameters()
    msg.model = p.model
    msg.parameter_hash = p.hash
    msg.source = p.source
    for n in NAMES:
        setattr(msg, n, float(getattr(p, n)))
    return msg


def params_from_msg(msg: HopperParameters) -> HopperParams:
    """Validated parameters from a message (the same checks as a YAML file)."""
    data = {"model": msg.model, **{n: getattr(msg, n) for n in NAMES}}
    return params_from_dict(data, source=f"robot_parameters ({msg.source})")
