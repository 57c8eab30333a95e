"""What the live view draws, without ROS or a server: the robot of a parameter set at a state
as a Foxglove ``SceneUpdate`` (JSON form), the hop state and the Poincaré report as flat JSON.

The scene (frame ``world``, z up, the ground at z = 0): the body, mover and foot as boxes at
the heights the model gives them, the series spring (body to foot) and the parallel spring
(body to mover) as zigzag lines, the ground as a thin slab, and the domain as the body's colour
and a label. Positions come from :class:`hopper_description.model.HopperModel` (no second copy
of the kinematics here).
"""

from __future__ import annotations

import numpy as np

from hopper_description.model import Domain, HopperModel
from hopper_description.urdf import COLOURS, SIZES

# Body colour per domain (r, g, b): flight blue, stance green, mover at its lower end red.
DOMAIN_COLOURS = {
    Domain.FLIGHT_LOCKED: (0.20, 0.45, 0.90),
    Domain.FLIGHT_FREE: (0.45, 0.70, 1.00),
    Domain.STANCE_FREE: (0.30, 0.80, 0.35),
    Domain.STANCE_LOCKED: (0.10, 0.55, 0.20),
    Domain.FLIGHT_BOTTOM: (0.95, 0.30, 0.25),
    Domain.STANCE_BOTTOM: (0.75, 0.15, 0.15),
}
UNKNOWN_COLOUR = (0.6, 0.6, 0.6)
MOVER_COLOUR, FOOT_COLOUR = COLOURS["mover"][:3], COLOURS["foot"][:3]  # as in the URDF
SPRING_COLOUR = (0.95, 0.80, 0.20)
BODY_SIZE, MOVER_SIZE, FOOT_SIZE = SIZES["body"], SIZES["mover"], SIZES["foot"]


def _time(t: float) -> dict:
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return {"sec": int(sec), "nsec": int(nsec)}


def _pose(x: float, y: float, z: float) -> dict:
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def _colour(rgb, a: float = 1.0) -> dict:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def _cube(z: float, size, rgb, x: float = 0.0) -> dict:
    return {
        "pose": _pose(x, 0.0, z),
        "size": {"x": size[0], "y": size[1], "z": size[2]},
        "color": _colour(rgb),
    }


def _spring(x: float, z_top: float, z_bottom: float, coils: int = 8, width: float = 0.012) -> dict:
    """A zigzag from z_top down to z_bottom at lateral offset x (a line strip)."""
    zs = np.linspace(z_top, z_bottom, 2 * coils + 1)
    xs = x + width * np.array([0.0, *[(-1) ** k for k in range(2 * coils - 1)], 0.0])
    return {
        "type": 0,  # LINE_STRIP
        "pose": _pose(0.0, 0.0, 0.0),
        "thickness": 0.004,
        "scale_invariant": False,
        "points": [{"x": float(a), "y": 0.0, "z": float(b)} for a, b in zip(xs, zs, strict=True)],
        "color": _colour(SPRING_COLOUR),
        "colors": [],
        "indices": [],
    }


def scene_update(model: HopperModel, t: float, q, domain: int) -> dict:
    """The robot at joint positions q = (z_b, y, delta) [m] in ``domain`` at time t [s]."""
    q = np.asarray(q, float)
    z_body = float(q[0])
    z_mover = model.mover_height(q)
    z_foot = model.foot_height(q)  # the sole
    d = Domain(domain) if domain in Domain._value2member_map_ else None
    body_rgb = DOMAIN_COLOURS.get(d, UNKNOWN_COLOUR)
    cubes = [
        _cube(-0.005, (0.4, 0.4, 0.01), (0.55, 0.5, 0.45)),  # the ground, top face at z = 0
        _cube(z_body + BODY_SIZE[2] / 2, BODY_SIZE, body_rgb),
        _cube(z_mover, MOVER_SIZE, MOVER_COLOUR),
        _cube(z_foot + FOOT_SIZE[2] / 2, FOOT_SIZE, FOOT_COLOUR),
    ]
    lines = [_spring(0.0, z_body, z_foot + FOOT_SIZE[2])]  # series spring, body to foot
    if model.params.k_p > 0:  # parallel spring, body to mover (beside the shaft)
        lines.append(_spring(0.035, z_body, z_mover + MOVER_SIZE[2] / 2, coils=5))
    label = d.label if d is not None else "unknown"
    text = {
        "pose": _pose(0.12, 0.0, z_body + 0.05),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": _colour((1.0, 1.0, 1.0)),
        "text": label,
    }
    entity = {
        "timestamp": _time(t),
        "frame_id": "world",
        "id": "hopper",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": "domain", "value": label}],
        "arrows": [],
        "cubes": cubes,
        "spheres": [],
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [text],
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def state_record(t: float, hop_index: int, domain: int, q, qd, forces: dict) -> dict:
    """The hop state as a flat record for plots (SI units; names as in HopState)."""
    d = Domain(domain) if domain in Domain._value2member_map_ else None
    rec = {
        "t": t,
        "hop_index": int(hop_index),
        "domain": int(domain),
        "domain_label": d.label if d is not None else "unknown",
        "z_b": float(q[0]),
        "y": float(q[1]),
        "delta": float(q[2]),
        "z_b_dot": float(qd[0]),
        "y_dot": float(qd[1]),
        "delta_dot": float(qd[2]),
    }
    rec.update({k: float(v) for k, v in forces.items()})
    return rec


SCENE_SCHEMA = {  # the part of foxglove.SceneUpdate the live view fills (JSON encoding)
    "title": "foxglove.SceneUpdate",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": {"type": "object"}},
    },
}

STATE_FIELDS = (
    "t",
    "hop_index",
    "domain",
    "z_b",
    "y",
    "delta",
    "z_b_dot",
    "y_dot",
    "delta_dot",
    "foot_height",
    "ground_force",
    "hardstop_force",
    "actuator_force",
    "energy",
)
STATE_SCHEMA = {
    "title": "hopper.HopState",
    "type": "object",
    "properties": {
        **{k: {"type": "number"} for k in STATE_FIELDS},
        "domain_label": {"type": "string"},
    },
}
POINCARE_SCHEMA = {
    "title": "hopper.PoincareReport",
    "type": "object",
    "properties": {
        "hop_index": {"type": "integer"},
        "max_modulus": {"type": "number"},
        "estimate_valid": {"type": "boolean"},
        "standard_error": {"type": "number"},
        "eigenvalues_real": {"type": "array", "items": {"type": "number"}},
        "eigenvalues_imag": {"type": "array", "items": {"type": "number"}},
        "apex_clearance": {"type": "number"},
        "target_clearance": {"type": "number"},
        "apex_error": {"type": "number"},
        "peak_force": {"type": "number"},
    },
}
