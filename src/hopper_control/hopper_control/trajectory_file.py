"""The trajectory file the playback controller loads (format documented in
docs/trajectory_format.md): a NumPy ``.npz`` archive, version 2.

It holds the optimal hop's metadata (model, cycle, parameter hash, clearance, cost, solver
statistics), the phases as solved, and the playback profile against time since touchdown on a
uniform grid: force ``u``, reference ``y``/``yd`` for PD tracking, the hold force for locked
flight, and the time since touchdown at which the apex occurs.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hopper_description.model import Domain, HopperModel
from hopper_description.parameters import HopperParams

from .optimal_hop import OptimalHop, PhaseSolution

FORMAT = "hopper_trajectory"
VERSION = 2  # 2: with content_hash


def content_hash(members: dict) -> str:
    """SHA-256 of every member but ``content_hash`` itself (name, type, shape and bytes, in
    name order): an edited sample, a swapped array, a changed field all change it."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(members):
        if name == "content_hash":
            continue
        a = np.asarray(members[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def default_trajectory_dir() -> Path:
    """Where ``optimize`` writes and the controller looks by default, the same from any
    working directory: ``$ROS_HOME/hopper/trajectories`` (``ROS_HOME`` defaults to ~/.ros)."""
    import os

    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "hopper" / "trajectories"


def trajectory_path(directory: str | Path, model: str, clearance: float) -> Path:
    """Where the trajectory of a model and foot clearance [m] lives: ``<model>_<H>.npz``."""
    return Path(directory) / f"{model}_{clearance:.2f}.npz"


class TrajectoryFileError(ValueError):
    """A trajectory file is unreadable, of another format or version, or for other parameters."""


class ParameterMismatchWarning(UserWarning):
    pass


@dataclass
class TrajectoryFile:
    model: str
    cycle: str
    parameter_hash: str
    clearance: float
    cost: float
    f_max: float
    solver: dict
    step: float  # [s] grid of the profile
    tau: np.ndarray  # [s] time since touchdown
    u: np.ndarray  # [N]
    y_ref: np.ndarray  # [m]
    yd_ref: np.ndarray  # [m/s]
    tau_apex: float  # [s] time since touchdown of the apex
    hold_force: float  # [N] constant pull that holds the mover in any locked flight (<= 0)
    apex_state: np.ndarray  # (6,) q, q' at the apex
    hop: OptimalHop

    @property
    def duration(self) -> float:
        return float(self.tau[-1])

    def force_at(self, tau: float) -> float:
        """Feed-forward force [N] at a time since touchdown (the hold before the first
        touchdown, the profile's last force after it)."""
        if not 0.0 <= tau:
            return self.hold_force
        if tau > self.tau[-1]:
            return float(self.u[-1])
        return float(np.interp(tau, self.tau, self.u))


def save_trajectory(path: str | Path, hop: OptimalHop, model: HopperModel, step: float = 2.5e-4):
    hold = hop.hold_force(model)
    tau, u, y_ref, yd_ref, tau_apex = hop.playback_profile(model, step)
    ph = hop.phases
    members = dict(
        format=FORMAT,
        version=VERSION,
        model=hop.model_name,
        cycle=hop.cycle,
        parameter_hash=hop.parameter_hash,
        clearance=hop.clearance,
        cost=hop.cost,
        f_max=hop.f_max,
        solver=json.dumps(hop.solver),
        step=step,
        tau=tau,
        u=u,
        y_ref=y_ref,
        yd_ref=yd_ref,
        tau_apex=tau_apex,
        hold_force=hold,
        apex_state=hop.apex_state,
        phase_domain=np.array([int(p.domain) for p in ph]),
        phase_actuated=np.array([p.actuated for p in ph]),
        phase_duration=np.array([p.duration for p in ph]),
        phase_nodes=np.array([len(p.u) for p in ph]),
        phase_x=np.concatenate([p.x for p in ph]),
        phase_u=np.concatenate([p.u for p in ph]),
    )
    members = {k: np.asarray(v) for k, v in members.items()}
    np.savez_compressed(path, content_hash=content_hash(members), **members)


def load_trajectory(
    path: str | Path, params: HopperParams | None = None, strict: bool = True
) -> TrajectoryFile:
    """Load a trajectory file; with ``params``, check that it was made for them (raise if
    ``strict``, else warn)."""
    from hopper_description.bounded_io import UnsafeFileError, checked_npz

    path = Path(path)
    try:  # a regular file of at most 16 MiB, each member's shape read before it is
        d = checked_npz(path)
    except UnsafeFileError as e:
        raise TrajectoryFileError(f"not a readable trajectory file: {e}") from None
    try:
        tf = _parse(path, d, params, strict)
    except TrajectoryFileError:
        raise
    except (KeyError, ValueError, TypeError, IndexError) as e:
        raise TrajectoryFileError(f"{path}: malformed trajectory file: {e!r}") from None
    _validate(path, tf, params)
    return tf


def _validate(path: Path, tf: TrajectoryFile, params: HopperParams | None):
    """A file is played only if every array is what the controller indexes: the grid from 0,
    uniform with ``step``, every array of its length and finite, forces within the peak."""

    def bad(what):
        raise TrajectoryFileError(f"{path}: {what}")

    tau = np.asarray(tf.tau, float)
    if tau.ndim != 1 or len(tau) < 2:
        bad(f"tau must hold at least 2 samples, got shape {tau.shape}")
    if not (np.isfinite(tf.step) and tf.step > 0):
        bad(f"step {tf.step!r} s is not a positive number")
    if not np.all(np.isfinite(tau)) or tau[0] != 0.0:
        bad("tau must be finite and start at 0 s")
    if np.max(np.abs(np.diff(tau) - tf.step)) > 1e-9:
        bad(f"tau is not a uniform grid of step {tf.step} s")
    for name in ("u", "y_ref", "yd_ref"):
        a = np.asarray(getattr(tf, name), float)
        if a.shape != tau.shape:
            bad(f"{name} has shape {a.shape}, tau {tau.shape}")
        if not np.all(np.isfinite(a)):
            bad(f"{name} holds a value that is not finite")
    scalars = {"tau_apex": tf.tau_apex, "hold_force": tf.hold_force, "clearance": tf.clearance}
    for name, v in scalars.items():
        if not np.isfinite(v):
            bad(f"{name} {v!r} is not finite")
    if not 0.0 <= tf.tau_apex <= tau[-1] or tf.hold_force > 0.0:
        bad("tau_apex must lie in the profile, hold_force must be a pull (<= 0)")
    x = np.asarray(tf.apex_state, float)
    if x.shape != (6,) or not np.all(np.isfinite(x)):
        bad(f"apex_state must be 6 finite numbers, got shape {x.shape}")
    for i, ph in enumerate(tf.hop.phases):
        n = len(ph.u)
        if n < 2 or ph.x.shape != (n, 6) or not (np.isfinite(ph.duration) and ph.duration > 0):
            bad(f"phase {i}: needs >= 2 mesh nodes of 6 states and a positive duration")
        if not (np.all(np.isfinite(ph.x)) and np.all(np.isfinite(ph.u))):
            bad(f"phase {i}: a value that is not finite")
    if not tf.hop.phases or not any(ph.domain.stance for ph in tf.hop.phases):
        bad("the hop has no stance phase")
    if params is not None:
        peak = max(float(np.max(np.abs(tf.u))), abs(tf.hold_force))
        if peak > params.f_peak * (1 + 1e-9):
            bad(f"a force of {peak:.1f} N exceeds the robot's peak force {params.f_peak:g} N")


def _parse(path: Path, d, params: HopperParams | None, strict: bool) -> TrajectoryFile:
    if "format" not in d or str(d["format"]) != FORMAT:
        raise TrajectoryFileError(f"{path}: not a {FORMAT} file")
    if int(d["version"]) != VERSION:
        raise TrajectoryFileError(f"{path}: version {int(d['version'])}, expected {VERSION}")
    stored, actual = str(d.get("content_hash", "")), content_hash(d)
    if stored != actual:
        raise TrajectoryFileError(
            f"{path}: content hash {stored[:12]} does not match its content ({actual[:12]}): "
            "the file was changed after it was written"
        )
    if params is not None and str(d["parameter_hash"]) != params.hash:
        msg = (
            f"{path}: made for parameters {d['parameter_hash']} ({d['model']}), "
            f"not for {params.hash} ({params.model}, {params.source}); re-run the optimizer"
        )
        if strict:
            raise TrajectoryFileError(msg)
        warnings.warn(msg, ParameterMismatchWarning, stacklevel=2)
    nodes = [int(n) for n in d["phase_nodes"]]
    if sum(nodes) != len(d["phase_x"]) or sum(nodes) != len(d["phase_u"]):
        raise TrajectoryFileError(
            f"{path}: phase nodes {nodes} do not add up to the {len(d['phase_x'])} mesh states"
        )
    phases, i = [], 0
    for dom, act, dur, n in zip(
        d["phase_domain"], d["phase_actuated"], d["phase_duration"], d["phase_nodes"], strict=True
    ):
        phases.append(
            PhaseSolution(
                Domain(int(dom)),
                bool(act),
                float(dur),
                d["phase_x"][i : i + n],
                d["phase_u"][i : i + n],
            )
        )
        i += n
    solver = json.loads(str(d["solver"]))
    hop = OptimalHop(
        str(d["model"]),
        str(d["cycle"]),
        float(d["clearance"]),
        str(d["parameter_hash"]),
        phases,
        float(d["cost"]),
        solver,
    )
    return TrajectoryFile(
        model=str(d["model"]),
        cycle=str(d["cycle"]),
        parameter_hash=str(d["parameter_hash"]),
        clearance=float(d["clearance"]),
        cost=float(d["cost"]),
        f_max=float(d["f_max"]),
        solver=solver,
        step=float(d["step"]),
        tau=d["tau"],
        u=d["u"],
        y_ref=d["y_ref"],
        yd_ref=d["yd_ref"],
        tau_apex=float(d["tau_apex"]),
        hold_force=float(d["hold_force"]),
        apex_state=d["apex_state"],
        hop=hop,
    )
