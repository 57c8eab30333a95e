"""Parameter table of the moving-mass hopper: the one source of truth for names, units, bounds.

Every consumer (simulator, optimizer, estimator, bridge, messages) reads parameters through
:class:`HopperParams`, built only by :func:`load_params` / :func:`params_from_dict`, which
validate every field against :data:`PARAMETER_TABLE` and name the field, the value and the
allowed range on error.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

MODELS = ("double", "single")


@dataclass(frozen=True)
class ParamSpec:
    """One row of the parameter table."""

    name: str
    unit: str
    default: float
    min: float
    max: float
    description: str


# name, unit, default (double-spring robot), min, max, description
PARAMETER_TABLE: tuple[ParamSpec, ...] = tuple(
    ParamSpec(*row)
    for row in (
        ("m_body", "kg", 0.90, 0.01, 50.0, "body mass (frame, motor shaft)"),
        ("m_mover", "kg", 1.85, 0.01, 50.0, "mover mass (forcer, electronics, battery)"),
        ("m_foot", "kg", 0.185, 0.001, 10.0, "foot mass below the series spring"),
        ("g", "m/s^2", 9.81, 1.0, 30.0, "gravitational acceleration"),
        ("k_p", "N/m", 8100.0, 0.0, 1.0e6, "parallel (upper) spring stiffness, 0 if absent"),
        ("k_s", "N/m", 7400.0, 1.0, 1.0e6, "series (lower) spring stiffness"),
        ("c_b", "N s/m", 1.5, 0.0, 1.0e3, "damping of the body on its rails"),
        ("c_p", "N s/m", 4.9, 0.0, 1.0e3, "damping between mover and body"),
        ("c_s", "N s/m", 5.6, 0.0, 1.0e3, "damping of the series spring"),
        ("l_leg", "m", 0.12, 0.001, 2.0, "body reference to foot sole at delta = 0"),
        ("l_mover", "m", 0.10, 0.0, 2.0, "body reference to mover at y = 0 (visual only)"),
        ("y_stroke", "m", 0.065, 0.001, 1.0, "mover travel below its hardstop"),
        ("delta_min", "m", -0.03, -1.0, 1.0, "largest extension of the series spring"),
        ("delta_max", "m", 0.10, -1.0, 1.0, "largest compression of the series spring"),
        ("f_peak", "N", 450.0, 1.0, 1.0e4, "motor peak force"),
        ("f_continuous", "N", 75.0, 0.1, 1.0e4, "motor continuous force rating"),
        ("motor_k_force", "N/A", 20.0, 0.01, 1.0e3, "motor force constant"),
        ("motor_k_emf", "V s/m", 20.0, 0.01, 1.0e3, "motor back-EMF constant"),
        ("motor_resistance", "Ohm", 2.2, 0.001, 1.0e3, "winding resistance"),
        ("motor_inductance", "H", 0.019, 0.0, 10.0, "winding inductance"),
        ("motor_v_supply", "V", 48.0, 1.0, 1.0e3, "supply voltage of the motor driver"),
        ("motor_thermal_tau", "s", 30.0, 0.01, 1.0e5, "winding thermal time constant (I^2 t)"),
        ("enc_body_resolution", "m/count", 1.0e-5, 1.0e-9, 1.0e-2, "body height encoder"),
        ("enc_mover_resolution", "m/count", 1.0e-6, 1.0e-9, 1.0e-2, "mover position encoder"),
        ("enc_spring_resolution", "m/count", 1.0e-5, 1.0e-9, 1.0e-2, "series spring sensor"),
    )
)
SPEC = {s.name: s for s in PARAMETER_TABLE}
NAMES = tuple(s.name for s in PARAMETER_TABLE)
# The fields identification fits from a robot's motion (drop tests, hops); the rest (masses,
# geometry, motor, sensors) are the robot's as built.
IDENTIFIED = ("k_p", "k_s", "c_b", "c_p", "c_s")


class ParameterError(ValueError):
    """A parameter set is invalid; the message names the field, the value and the range."""


@dataclass(frozen=True)
class HopperParams:
    """A validated parameter set (SI units). Build it with :func:`params_from_dict`."""

    model: str
    m_body: float
    m_mover: float
    m_foot: float
    g: float
    k_p: float
    k_s: float
    c_b: float
    c_p: float
    c_s: float
    l_leg: float
    l_mover: float
    y_stroke: float
    delta_min: float
    delta_max: float
    f_peak: float
    f_continuous: float
    motor_k_force: float
    motor_k_emf: float
    motor_resistance: float
    motor_inductance: float
    motor_v_supply: float
    motor_thermal_tau: float
    enc_body_resolution: float
    enc_mover_resolution: float
    enc_spring_resolution: float
    source: str = field(default="defaults", compare=False)

    @property
    def m_total(self) -> float:
        """M0 of eq. (1): body + mover + foot [kg]."""
        return self.m_body + self.m_mover + self.m_foot

    def as_dict(self) -> dict[str, Any]:
        d = {"model": self.model}
        d.update({n: getattr(self, n) for n in NAMES})
        return d

    def replace(self, **changes) -> HopperParams:
        d = self.as_dict()
        d.update(changes)
        return params_from_dict(d, source=self.source)

    @property
    def hash(self) -> str:
        """First 16 hex digits of the sha256 of the canonical JSON of the set (not the source)."""
        blob = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


assert tuple(f.name for f in fields(HopperParams))[1:-1] == NAMES


def _check_value(name: str, value: Any) -> float:
    spec = SPEC[name]
    allowed = f"allowed range [{spec.min:g}, {spec.max:g}] {spec.unit}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(
            f"parameter '{name}': expected a number in {spec.unit}, got {value!r} "
            f"({type(value).__name__}); {allowed}"
        )
    try:
        v = float(value)
    except OverflowError:  # an integer beyond any float (hundreds of digits)
        raise ParameterError(
            f"parameter '{name}': an integer of {value.bit_length()} bits is out of range; "
            f"{allowed}"
        ) from None
    if not math.isfinite(v):
        raise ParameterError(f"parameter '{name}': value {v} is not finite; {allowed}")
    if not spec.min <= v <= spec.max:
        raise ParameterError(f"parameter '{name}': value {v:g} is out of range; {allowed}")
    return v


def params_from_dict(data: dict[str, Any], source: str = "dict") -> HopperParams:
    """Validate a complete parameter mapping (every field required, no unknown field)."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a mapping of parameters, got {type(data)}")
    odd = [k for k in data if not isinstance(k, str)]
    if odd:
        raise ParameterError(f"{source}: parameter names must be text, got {odd[:5]!r}")
    unknown = sorted(set(data) - set(NAMES) - {"model"})
    if unknown:
        raise ParameterError(
            f"{source}: unknown parameter(s) {unknown}; known: model, {', '.join(NAMES)}"
        )
    missing = [n for n in ("model", *NAMES) if n not in data]
    if missing:
        raise ParameterError(f"{source}: missing parameter(s) {missing}")
    model = data["model"]
    if model not in MODELS:
        raise ParameterError(f"parameter 'model': value {model!r} is not one of {MODELS}")
    values = {n: _check_value(n, data[n]) for n in NAMES}
    # Relations between fields.
    lo, hi = values["delta_min"], values["delta_max"]
    if lo >= hi:
        raise ParameterError(
            f"parameter 'delta_min': value {lo:g} m is not below delta_max = {hi:g} m; "
            f"the range of motion needs delta_min < delta_max"
        )
    if not lo <= 0.0 <= hi:
        raise ParameterError(
            f"parameters 'delta_min' ({lo:g} m), 'delta_max' ({hi:g} m): the range of motion "
            "must contain the relaxed spring, allowed delta_min <= 0 <= delta_max"
        )
    if values["f_continuous"] > values["f_peak"]:
        raise ParameterError(
            f"parameter 'f_continuous': value {values['f_continuous']:g} N exceeds "
            f"f_peak = {values['f_peak']:g} N; allowed range [0.1, f_peak] N"
        )
    if model == "single" and values["k_p"] != 0.0:
        raise ParameterError(
            f"parameter 'k_p': value {values['k_p']:g} N/m with model 'single'; "
            "the single-spring robot has no parallel spring, allowed range [0, 0] N/m"
        )
    return HopperParams(model=model, source=source, **values)


def load_params(path: str | Path) -> HopperParams:
    """Load and validate a YAML parameter file: ``model`` and every table field, flat or in
    the form of a ROS 2 parameter file (see :func:`robot_fields`). The file is read bounded
    (:mod:`hopper_description.bounded_io`: a regular file of at most 1 MiB, YAML without
    aliases, nested at most 32 deep, no key twice)."""
    from .bounded_io import MAX_PARAMETER_FILE, UnsafeFileError, load_yaml, read_text_bounded

    path = Path(path)
    try:
        text = read_text_bounded(path, MAX_PARAMETER_FILE, "parameter file")
        data = load_yaml(text, str(path))
    except UnsafeFileError as e:
        raise ParameterError(str(e)) from None
    return params_from_dict(robot_fields(data, str(path)), source=str(path))


def same_robot(params: HopperParams, identified: HopperParams) -> bool:
    """Whether ``identified`` is a refinement of ``params``: the same model and every field
    but the :data:`IDENTIFIED` ones equal."""
    return params.model == identified.model and all(
        getattr(params, n) == getattr(identified, n) for n in NAMES if n not in IDENTIFIED
    )


def save_params(params: HopperParams, path: str | Path, comment: str = "") -> Path:
    """Write a set as a ROS 2 parameter file (``/**: ros__parameters:``) that
    :func:`load_params` and ``--params-file`` read; ``comment`` heads it (one ``#`` per line)."""
    import yaml

    path = Path(path)
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    body = yaml.safe_dump({"/**": {"ros__parameters": params.as_dict()}}, sort_keys=False)
    path.write_text(head + body)
    return path


# Parameters a ``/**`` entry of a robot file may hold besides the robot's fields: it applies
# to every node, and these are every ROS node's own.
ALL_NODES = ("use_sim_time",)


def robot_fields(data: Any, source: str = "parameter file") -> Any:
    """The parameter mapping of a file in either form: flat (``model`` and the fields), or a
    ROS 2 parameter file (``<node or /**>: {ros__parameters: {...}}``, entries merged in file
    order as ROS merges them). In an entry for every node (``/**``) an unknown key is refused
    with its name; an entry for a named node may hold that node's other parameters (the node
    refuses those it does not declare)."""
    if not (isinstance(data, dict) and data):
        return data
    entries = list(data.items())
    if not all(isinstance(v, dict) and "ros__parameters" in v for _k, v in entries):
        return data
    merged: dict[str, Any] = {}
    for key, v in entries:
        params = v["ros__parameters"]
        if not isinstance(params, dict):
            raise ParameterError(f"ros__parameters must be a mapping, got {type(params).__name__}")
        if key == "/**":
            unknown = sorted(
                str(k) for k in params if k not in SPEC and k != "model" and k not in ALL_NODES
            )
            if unknown:
                raise ParameterError(
                    f"{source}: unknown parameter(s) {unknown} under /**; known: model, "
                    f"{', '.join(NAMES)}, {', '.join(ALL_NODES)}"
                )
        merged.update(params)
    return {k: v for k, v in merged.items() if k in SPEC or k == "model"}


def config_dir() -> Path:
    """Directory of the shipped parameter files (source tree or installed share/)."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "config", here.parents[3] / "share/hopper_description/config"):
        if (candidate / "double_spring.yaml").exists():
            return candidate
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("hopper_description")) / "config"
    except Exception as e:
        raise FileNotFoundError("hopper_description config directory not found") from e


def default_params(model: str = "double") -> HopperParams:
    """The shipped default parameter set of the double- or single-spring robot."""
    if model not in MODELS:
        raise ParameterError(f"model {model!r} is not one of {MODELS}")
    return load_params(config_dir() / f"{model}_spring.yaml")


def table_markdown() -> str:
    """The parameter table as Markdown (for docs and reports)."""
    lines = ["| name | unit | default | min | max | description |", "|---|---|---|---|---|---|"]
    for s in PARAMETER_TABLE:
        lines.append(
            f"| `{s.name}` | {s.unit} | {s.default:g} | {s.min:g} | {s.max:g} | {s.description} |"
        )
    return "\n".join(lines)
