"""The robot as URDF, generated from a parameter set: three bodies on prismatic joints.

    world --body_height (z, up)--> body --mover_deflection (down)--> mover
                                   body --spring_deflection (z, up)--> foot

The joint names are :data:`hopper_description.model.JOINT_NAMES` (those of ``joint_states``);
the joint origins place each body where the model puts it: the mover at ``z_b - y - l_mover``,
the foot sole at ``z_b + delta - l_leg``. Masses are the set's, limits its stroke and spring
range; the shapes are for viewing only (a box per body, the springs drawn by the live view).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .model import JOINT_NAMES
from .parameters import HopperParams

COLOURS = {
    "body": (0.55, 0.57, 0.6, 1.0),
    "mover": (0.85, 0.45, 0.1, 1.0),
    "foot": (0.2, 0.2, 0.2, 1.0),
}
SIZES = {"body": (0.06, 0.06, 0.04), "mover": (0.1, 0.1, 0.03), "foot": (0.04, 0.04, 0.01)}  # [m]


def _box_inertia(mass: float, size) -> dict[str, str]:
    x, y, z = size
    k = mass / 12.0
    return {
        "ixx": f"{k * (y * y + z * z):.6g}",
        "iyy": f"{k * (x * x + z * z):.6g}",
        "izz": f"{k * (x * x + y * y):.6g}",
        "ixy": "0",
        "ixz": "0",
        "iyz": "0",
    }


def _link(robot, name: str, mass: float):
    link = ET.SubElement(robot, "link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{mass:.6g}")
    ET.SubElement(inertial, "inertia", _box_inertia(mass, SIZES[name]))
    visual = ET.SubElement(link, "visual")
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "box", size=" ".join(f"{v:g}" for v in SIZES[name]))
    material = ET.SubElement(visual, "material", name=f"{name}_colour")
    ET.SubElement(material, "color", rgba=" ".join(f"{v:g}" for v in COLOURS[name]))


def _prismatic(robot, name, parent, child, z0, axis_z, lower, upper, effort):
    j = ET.SubElement(robot, "joint", name=name, type="prismatic")
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=f"0 0 {z0:.6g}", rpy="0 0 0")
    ET.SubElement(j, "axis", xyz=f"0 0 {axis_z:g}")
    ET.SubElement(
        j,
        "limit",
        lower=f"{lower:.6g}",
        upper=f"{upper:.6g}",
        effort=f"{effort:.6g}",
        velocity="20",
    )


def urdf_of(params: HopperParams, name: str | None = None) -> str:
    """The URDF (XML text) of the robot with these parameters."""
    p = params
    robot = ET.Element("robot", name=name or f"hopper_{p.model}_spring")
    source = Path(p.source).name if p.source else "defaults"
    robot.append(ET.Comment(f" generated from parameter set {p.hash} ({source}) "))
    ET.SubElement(robot, "link", name="world")
    _link(robot, "body", p.m_body)
    _link(robot, "mover", p.m_mover)
    _link(robot, "foot", p.m_foot)
    body_height, mover_deflection, spring_deflection = JOINT_NAMES
    # Body height above the ground: gravity alone acts on it (no actuator).
    _prismatic(robot, body_height, "world", "body", 0.0, 1.0, 0.0, 5.0, 0.0)
    # The motor acts between body and mover; y grows as the mover goes down.
    _prismatic(
        robot, mover_deflection, "body", "mover", -p.l_mover, -1.0, 0.0, p.y_stroke, p.f_peak
    )
    # The series spring: the foot moves up relative to the body as it compresses.
    _prismatic(
        robot, spring_deflection, "body", "foot", -p.l_leg, 1.0, p.delta_min, p.delta_max, 0.0
    )
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
