"""The loop the nodes run, offline and ROS-free: the simulator core sampled at the control
period, the phase estimator and the playback/PD controller chained as the robot interface's
loop calls them (time reset at the *detected* touchdown, the flight hold, the zero-order hold,
the actuation delay), and its apex return map.

The map's state is the apex section of the robot plus the time since the last detected
touchdown at the apex: with force in flight (the single-spring robot) the flight part of the
next hop depends on it, so a map that restarts that time at each apex would describe another
controller. Its eigenvalues are checked by :func:`error_ratios`, a direct multi-hop run from a
perturbed apex against the unperturbed one.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from hopper_control.controller import ControllerConfig, PlaybackController
from hopper_control.estimator import EstimatorConfig, SampleEstimator
from hopper_control.loop import ControlChain
from hopper_control.trajectory_file import TrajectoryFile
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import STATE_NAMES, HopperModel, S
from hopper_sim.sensors import SensorConfig
from hopper_sim.sim_core import SimConfig, SimulatorCore

from .analysis import section_names

TAU = "tau_apex"  # the extra map coordinate: time since the detected touchdown at the apex [s]
NOISE_FREE = SensorConfig(pos_noise=(0.0, 0.0, 0.0), vel_noise=(0.0, 0.0, 0.0), quantize=False)


@dataclass
class Apex:
    x: np.ndarray  # (6,) true state at the apex
    tau: float  # [s] since the detected touchdown (NaN before the first)
    t: float  # [s]
    force_log: np.ndarray | None = None  # (n, 3): t [s], applied force [N], true y' [m/s]


class NodeLoop:
    """One robot and its control chain, stepped one control period at a time.

    ``x0``: the initial state (default the trajectory's optimal apex); the estimator starts
    there with the last touchdown ``tau_apex`` ago, as in the periodic hop. ``delay``: the
    actuation delay [periods] (0: lockstep)."""

    def __init__(
        self,
        model: HopperModel,
        traj: TrajectoryFile,
        kp: float = 0.0,
        kd: float = 0.0,
        delay: int = 0,
        sensors: SensorConfig = NOISE_FREE,
        x0=None,
        period: float = 1e-3,
        controller: ControllerConfig | None = None,
    ):
        self.model = model
        cfg = controller or ControllerConfig()
        cfg = ControllerConfig(
            **{**cfg.__dict__, "kp": kp, "kd": kd, "period": period},
        )
        cfg.actuation_delay = delay * period
        self.sim = SimulatorCore(
            model.params,
            SimConfig(period=period, actuation_delay_periods=delay, sensors=sensors),
        )
        x0 = traj.apex_state if x0 is None else np.asarray(x0, float)
        self.sim.sim.reset(x0.copy(), None, 0.0)
        est = SampleEstimator(model, EstimatorConfig(period=period))
        key = ((True,) * 3, (True,) * 3)
        est.warm(*key)
        est.est = est._built[key]
        est.est.reset(x0)
        est.est.t_touchdown = -traj.tau_apex
        self.chain = ControlChain(est, PlaybackController(traj, ActuatorLimits(model.params), cfg))

    def tau(self, t: float) -> float:
        td = self.chain.estimator.est.t_touchdown
        return float("nan") if td is None else t - td

    def next_apex(self, max_time: float = 3.0, log: bool = False) -> Apex:
        """Run to the next true apex; ``log`` keeps the applied force and true y' per period."""
        sim, chain = self.sim, self.chain
        rows = []
        t_end = sim.t + max_time
        while sim.t < t_end:
            pos, vel = sim.measure()
            _out, cmd, _rep = chain.update(sim.t, pos, vel, sim.force)
            sim.command_for(cmd.force, cmd.enabled, sim.k)
            if log:
                rows.append((sim.t, sim.force, sim.sim.x[S.YD]))
            for e in sim.step():
                if e.kind == "apex":
                    if log:
                        rows[-1] = (sim.t - sim.cfg.period, sim.force, sim.sim.x[S.YD])
                    return Apex(
                        e.x_minus.copy(), self.tau(e.t), e.t, np.array(rows) if log else None
                    )
        raise RuntimeError(f"no apex within {max_time} s")

    def kick(self, dx, dtau: float = 0.0):
        """Perturb the true state by ``dx`` (6,) and the estimator's touchdown time so that
        the time since touchdown grows by ``dtau`` [s]."""
        x = self.sim.sim.x.copy() + np.asarray(dx, float)
        x[S.Y] = max(x[S.Y], 0.0)
        self.sim.sim.reset(x, None, self.sim.sim.t)
        est = self.chain.estimator.est
        if est.t_touchdown is not None:
            est.t_touchdown -= dtau


def _section(model: HopperModel, names, apex: Apex) -> np.ndarray:
    return np.array([apex.tau if n == TAU else apex.x[STATE_NAMES.index(n)] for n in names])


def _kick_of(model: HopperModel, names, d) -> tuple[np.ndarray, float]:
    """The state change of a section change ``d`` (z_b' keeps the apex's zero momentum)."""
    dx, dtau = np.zeros(6), 0.0
    for n, v in zip(names, d, strict=True):
        if n == TAU:
            dtau = v
        else:
            dx[STATE_NAMES.index(n)] = v
    M0 = model.M[0]
    dx[S.ZD_B] = -(M0[1] * dx[S.YD] + M0[2] * dx[S.DELTAD]) / M0[0]
    return dx, dtau


@dataclass
class LoopReturnMap:
    names: tuple[str, ...]
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    apex_error: float  # [m] of the first apex from the optimal one, unperturbed

    @property
    def max_modulus(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))


EPS = {"z_b": 1e-4, "y": 1e-4, "delta": 1e-4, "yd": 1e-3, "deltad": 1e-3, TAU: 1e-4}


def loop_return_map(model: HopperModel, traj: TrajectoryFile, kp=0.0, kd=0.0, delay=0):
    """Jacobian of the loop's apex-to-apex map at the optimal apex, by central differences of
    the sampled loop. The steps (0.1 mm, 1 mm/s, 0.1 ms) sit above the loop's sampling
    roughness (the touchdown falls elsewhere in the period: about 1e-5 m of apex height) and
    well inside the map's linear range."""
    base = NodeLoop(model, traj, kp, kd, delay)
    names = (*section_names(traj.apex_state), TAU)
    first = copy.deepcopy(base).next_apex()
    n = len(names)
    J = np.zeros((n, n))
    for i, name in enumerate(names):
        cols = []
        for sign in (1.0, -1.0):
            d = np.zeros(n)
            d[i] = sign * EPS[name]
            if name == "y" and traj.apex_state[S.Y] + d[i] < 0.0:
                d[i] = 0.0  # one-sided at the stop
            loop = copy.deepcopy(base)
            loop.kick(*_kick_of(model, names, d))
            cols.append((_section(model, names, loop.next_apex()), d[i]))
        (a, da), (b, db) = cols
        J[:, i] = (a - b) / (da - db)
    err = float(model.foot_height(first.x[:3]) - traj.clearance)
    return LoopReturnMap(names, J, np.linalg.eigvals(J), err)


def error_ratios(
    model: HopperModel,
    traj: TrajectoryFile,
    rm: LoopReturnMap,
    kp=0.0,
    kd=0.0,
    delay=0,
    size: float = 10.0,
    hops: int = 6,
):
    """Direct multi-hop check of the dominant eigenvalue: the loop started from the optimal
    apex kicked along the dominant eigenvector (``size`` map steps :data:`EPS` in its
    largest component: 1 mm, 10 mm/s or 1 ms at 10), run against the unkicked loop for
    ``hops`` hops. The kick's mode is read from each apex's section error through the left
    eigenvector (the other modes drop out); the ratios of its successive values are the
    eigenvalue's modulus, hop by hop, as long as the run stays linear.

    Returns (apex body height errors [m] hop by hop, ratios)."""
    lam, V = np.linalg.eig(rm.jacobian)
    k = int(np.argmax(np.abs(lam)))
    W = np.linalg.inv(V)  # rows: left eigenvectors
    scale = np.array([EPS[n] for n in rm.names])
    v = V[:, k].real
    v = v * size / np.abs(v / scale).max()
    nominal, kicked = NodeLoop(model, traj, kp, kd, delay), NodeLoop(model, traj, kp, kd, delay)
    kicked.kick(*_kick_of(model, rm.names, v))
    modes, heights = [complex(W[k] @ v)], []
    for _ in range(hops):
        try:
            a, b = nominal.next_apex(), kicked.next_apex()
        except RuntimeError:
            break
        e = _section(model, rm.names, b) - _section(model, rm.names, a)
        heights.append(float(e[0]))
        modes.append(complex(W[k] @ e))
    ratios = [abs(modes[i + 1] / modes[i]) for i in range(len(modes) - 1)]
    return heights, ratios
