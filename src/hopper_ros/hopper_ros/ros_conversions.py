"""Message conversions shared by the hopper nodes: the parameter set <->
hopper_msgs/HopperParameters, the robot interface's sample <-> sensor_msgs/JointState, the
model's event names <-> HopEvent codes."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from hopper_description.model import EVENT_IMPACT, EVENT_RELEASE, JOINT_NAMES
from hopper_description.parameters import NAMES, HopperParams, params_from_dict
from hopper_msgs.msg import HopEvent, HopperParameters

# Event names of the model (and "apex", and the simulator's "perturbation") -> HopEvent
# codes: the constant of the same name.
EVENT_CODES = {
    k: getattr(HopEvent, k.upper()) for k in (*EVENT_IMPACT, *EVENT_RELEASE, "apex", "perturbation")
}
EVENT_KINDS = {v: k for k, v in EVENT_CODES.items()}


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


def joint_state_msg(stamp, positions, velocities, force: float) -> JointState:
    """The robot interface's sample: q [m], q' [m/s] (NaN where not measured) in the model's
    joint order, the motor force [N] as the mover joint's effort. No velocity measured at all
    (the board's encoders) is an empty velocity array, the JointState convention."""
    js = JointState()
    js.header.stamp = stamp
    js.name = list(JOINT_NAMES)
    js.position = [float(v) for v in positions]
    vel = [float(v) for v in velocities]
    js.velocity = [] if all(v != v for v in vel) else vel  # v != v: NaN
    js.effort = [0.0, float(force), 0.0]
    return js


def joint_state_sample(msg: JointState) -> tuple[np.ndarray, np.ndarray, float]:
    """(q [m], q' [m/s], motor force [N]) of a JointState in the model's joint order, whatever
    the message's order; NaN velocities when the message carries none."""
    names = list(msg.name)
    idx = [names.index(j) for j in JOINT_NAMES]
    pos = np.array([msg.position[i] for i in idx], dtype=float)
    vel = (
        np.array([msg.velocity[i] for i in idx], dtype=float)
        if len(msg.velocity) == len(names)
        else np.full(3, np.nan)
    )
    u = float(msg.effort[idx[1]]) if len(msg.effort) == len(names) else 0.0
    return pos, vel, u
