"""The URDF generated from a parameter set: masses, joint names, limits and the placement of
each body agree with the model."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hopper_description.model import JOINT_NAMES, HopperModel
from hopper_description.parameters import default_params
from hopper_description.urdf import urdf_of


def _frames(root, q):
    """World z of each link's frame for joint positions q (the chain of prismatic joints)."""
    z = {"world": 0.0}
    joints = {j.get("name"): j for j in root.iter("joint")}
    for _ in range(3):
        for name, j in joints.items():
            parent, child = j.find("parent").get("link"), j.find("child").get("link")
            if parent in z and child not in z:
                z0 = float(j.find("origin").get("xyz").split()[2])
                axis = float(j.find("axis").get("xyz").split()[2])
                z[child] = z[parent] + z0 + axis * q[JOINT_NAMES.index(name)]
    return z


@pytest.mark.parametrize("model", ["double", "single"])
def test_urdf_follows_the_parameter_set(model):
    p = default_params(model)
    root = ET.fromstring(urdf_of(p))
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in root.iter("link")
        if link.find("inertial") is not None
    }
    assert masses == pytest.approx({"body": p.m_body, "mover": p.m_mover, "foot": p.m_foot})
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert tuple(joints) == JOINT_NAMES
    assert all(j.get("type") == "prismatic" for j in joints.values())
    stroke = joints["mover_deflection"].find("limit")
    assert (float(stroke.get("lower")), float(stroke.get("upper"))) == (0.0, p.y_stroke)
    spring = joints["spring_deflection"].find("limit")
    assert float(spring.get("lower")) == p.delta_min and float(spring.get("upper")) == p.delta_max
    m = HopperModel(p)
    for q in ([0.5, 0.0, 0.0], [0.4, 0.03, -0.02], [0.3, p.y_stroke, 0.05]):
        z = _frames(root, q)
        assert z["body"] == pytest.approx(q[0])
        assert z["mover"] == pytest.approx(m.mover_height(np.array(q)))
        assert z["foot"] == pytest.approx(m.foot_height(np.array(q)))
