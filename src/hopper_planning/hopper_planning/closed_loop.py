"""The loop the nodes run, offline and ROS-free: the simulator core sampled at the control
period, the phase estimator and the playback/PD controller chained as the robot interface's
loop calls them (time reset at the *detected* touchdown, the flight hold, the zero-order hold,
the actuation delay), and its apex return map.

The map's state is the apex section of the robot plus the time since the last detected
touchdown at the apex: with force in flight (the single-spring robot) the flight part of the
next hop depends on it, so a map that restarts that time at each apex would describe another
controller. The map is linearized at the sampled loop's own fixed point
(:func:`loop_fixed_point`, shooting on the map from the optimal apex: the zero-order hold and
the detected touchdown move the loop's apex off the optimizer's by a fraction of a
millimetre), and its dominant eigenvalue is checked by :func:`error_ratios`, a direct
multi-hop run kicked from that fixed point.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from hopper_control.controller import ControllerConfig, PlaybackController
from hopper_control.estimator import EstimatorConfig, SampleEstimator
from hopper_control.loop import ControlChain
from hopper_control.trajectory_file import TrajectoryFile
from hopper_description import metrics
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import STATE_NAMES, Domain, HopperModel, S
from hopper_sim.sensors import SensorConfig
from hopper_sim.sim_core import SimConfig, SimulatorCore

from .analysis import section_names

TAU = "tau_apex"  # the extra map coordinate: time since the detected touchdown at the apex [s]
# The regulated loop's own state: the apex regulator's integral (the stance force's scale at
# zero error, minus one) before its update at the apex (dimensionless).
REG = "regulator_integral"
NOISE_FREE = SensorConfig(pos_noise=(0.0, 0.0, 0.0), vel_noise=(0.0, 0.0, 0.0), quantize=False)


@dataclass
class Apex:
    x: np.ndarray  # (6,) true state at the apex
    tau: float  # [s] since the detected touchdown (NaN before the first)
    t: float  # [s]
    force_log: np.ndarray | None = None  # (n, 4): t [s], force [N], true y' [m/s], domain
    integral: float = 0.0  # the apex regulator's integral (before its update at this apex)


class NodeLoop:
    """One robot and its control chain, stepped one control period at a time.

    ``x0``: the initial state (default the trajectory's optimal apex); the estimator starts
    there with the last touchdown ``tau_apex`` ago, as in the periodic hop. ``delay``: the
    actuation delay [periods] (0: lockstep); ``perturb_every``/``perturb_size`` kick the
    body height at every n-th apex by that much [m], alternating in sign (the simulator's
    automatic perturbation). ``believed``: the model of the estimator and the controller when
    it is not the robot's (default ``model``: a robot whose model is right)."""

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
        perturb_every: int = 0,
        perturb_size: float = 0.005,
        believed: HopperModel | None = None,
    ):
        self.model = model
        believed = believed or model
        cfg = controller or ControllerConfig()
        cfg = ControllerConfig(
            **{**cfg.__dict__, "kp": kp, "kd": kd, "period": period},
        )
        cfg.actuation_delay = delay * period
        self.sim = SimulatorCore(
            model.params,
            SimConfig(
                period=period,
                actuation_delay_periods=delay,
                sensors=sensors,
                perturb_every=perturb_every,
                perturb_size=perturb_size,
            ),
        )
        x0 = traj.apex_state if x0 is None else np.asarray(x0, float)
        self.sim.sim.reset(x0.copy(), None, 0.0)
        est = SampleEstimator(believed, EstimatorConfig(period=period))
        key = ((True,) * 3, (True,) * 3)
        est.warm(*key)
        est.est = est._built[key]
        est.est.reset(x0)
        est.est.t_touchdown = -traj.tau_apex
        est.est._apex_armed = False  # the start apex is taken below, not a sample later
        limits = ActuatorLimits(believed.params)
        self.chain = ControlChain(est, PlaybackController(traj, limits, cfg))
        # The loop starts at an apex, which the estimator does not see (no flight before it):
        # the controller takes it at the first sample, so the first stance is regulated too.
        self._start_apex = True

    def tau(self, t: float) -> float:
        td = self.chain.estimator.est.t_touchdown
        return float("nan") if td is None else t - td

    def next_apex(self, max_time: float = 3.0, log: bool = False, samples=None) -> Apex:
        """Run to the next true apex; ``log`` keeps the applied force and true y' per period;
        ``samples`` (a list) gets each period's sample as the robot interface publishes it
        and the estimator's events on it: ``(t, pos, vel, u, events)`` with ``u`` the force
        that acted over the period before it, ``events`` the event kinds."""
        sim, chain = self.sim, self.chain
        rows = []
        t_end = sim.t + max_time
        while sim.t < t_end:
            pos, vel = sim.measure()
            if self._start_apex:
                self._start_apex = False
                chain.controller.on_apex(self.model.foot_height(sim.sim.x[:3]))
            out, cmd, rep = chain.update(sim.t, pos, vel, sim.force)
            if samples is not None:
                kinds = [] if rep else [k for k, _a, _b in out.events]
                samples.append((sim.t, pos, vel, sim.force, kinds))
            sim.command_for(cmd.force, cmd.enabled, sim.k)
            t, yd, domain = sim.t, sim.sim.x[S.YD], int(sim.sim.domain)
            events = sim.step()
            if log:  # the force that acted over the period (after the delay's schedule)
                rows.append((t, sim.force, yd, domain))
            for e in events:
                if e.kind == "apex":
                    log_rows = np.array(rows) if log else None
                    integral = chain.controller._integral
                    return Apex(e.x_minus.copy(), self.tau(e.t), e.t, log_rows, integral)
        raise RuntimeError(f"no apex within {max_time} s")

    def kick(self, dx, dtau: float = 0.0, dintegral: float = 0.0):
        """Perturb the true state by ``dx`` (6,), the estimator's touchdown time so that the
        time since touchdown grows by ``dtau`` [s], and the apex regulator's integral."""
        self.chain.controller._integral += dintegral
        x = self.sim.sim.x.copy() + np.asarray(dx, float)
        x[S.Y] = max(x[S.Y], 0.0)
        self.sim.sim.reset(x, None, self.sim.sim.t)
        est = self.chain.estimator.est
        if est.t_touchdown is not None:
            est.t_touchdown -= dtau


def _section(model: HopperModel, names, apex: Apex) -> np.ndarray:
    extra = {TAU: apex.tau, REG: apex.integral}
    return np.array([extra[n] if n in extra else apex.x[STATE_NAMES.index(n)] for n in names])


def _kick_of(model: HopperModel, names, d) -> tuple[np.ndarray, float, float]:
    """The state change of a section change ``d`` (z_b' keeps the apex's zero momentum)."""
    dx, dtau, dint = np.zeros(6), 0.0, 0.0
    for n, v in zip(names, d, strict=True):
        if n == TAU:
            dtau = v
        elif n == REG:
            dint = v
        else:
            dx[STATE_NAMES.index(n)] = v
    M0 = model.M[0]
    dx[S.ZD_B] = -(M0[1] * dx[S.YD] + M0[2] * dx[S.DELTAD]) / M0[0]
    return dx, dtau, dint


@dataclass
class LoopReturnMap:
    names: tuple[str, ...]
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    apex_error: float  # [m] of the first apex from the optimal one, unperturbed
    size: float = 0.0  # kicks of the fit, in steps EPS
    misfit: float = 0.0  # RMS residual of the affine fit over the response
    # Where the map was linearized: the section's offset from the optimal apex (0: there),
    # and how far one hop from there lands from it, in steps EPS (max over the section).
    start: np.ndarray | None = None
    start_residual: float = float("nan")

    @property
    def max_modulus(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))


EPS = {"z_b": 1e-4, "y": 1e-4, "delta": 1e-4, "yd": 1e-3, "deltad": 1e-3, TAU: 1e-4, REG: 1e-3}


def map_names(traj: TrajectoryFile, controller: ControllerConfig | None = None) -> tuple:
    """The loop's map coordinates: the apex section, the time since touchdown, and with the
    apex regulator on its integral."""
    reg = (REG,) if controller is not None and controller.apex_regulation else ()
    return (*section_names(traj.apex_state), TAU, *reg)


def loop_return_map(
    model: HopperModel,
    traj: TrajectoryFile,
    kp=0.0,
    kd=0.0,
    delay=0,
    sizes=(10.0, 3.0, 1.0),
    seed=0,
    linear=0.1,
    start=None,
    controller: ControllerConfig | None = None,
) -> LoopReturnMap:
    """Jacobian of the loop's apex-to-apex map at the optimal apex (or at the section offset
    ``start`` from it, e.g. the loop's fixed point): the affine fit of one hop
    from ``8 n`` apexes kicked at random within ``size`` steps :data:`EPS` of it (1 mm,
    10 mm/s, 1 ms at 10).

    The sampled loop is rough on a small scale (where the touchdown falls in the period moves
    the next apex by up to about 0.1 mm), so a finite difference at one small step is not its
    linearization; a fit over kicks that spread the touchdown across the period is. Large
    kicks leave the linear range where the mover nears a stop (the single-spring hop passes
    within millimetres of it). So the sizes are tried largest first, and the first whose fit
    explains the responses within ``linear`` (residual over response, RMS) is taken.
    ``controller``: the controller's configuration beyond the gains (with the apex regulator
    on, its integral is a coordinate of the map)."""
    names = map_names(traj, controller)
    n = len(names)
    base = loop_at(model, traj, names, start, kp, kd, delay, controller)
    first = copy.deepcopy(base).next_apex()
    best = None
    for size in sizes:
        scale = np.array([EPS[name] for name in names]) * size
        rng = np.random.default_rng(seed)
        D, Y = [], []
        for _ in range(8 * n):
            d = rng.uniform(-1.0, 1.0, n) * scale
            if "y" in names and traj.apex_state[S.Y] + d[names.index("y")] < 0.0:
                d[names.index("y")] *= -1.0  # y >= 0: stay off the stop
            loop = copy.deepcopy(base)
            loop.kick(*_kick_of(model, names, d))
            D.append(d)
            Y.append(_section(model, names, loop.next_apex()))
        X = np.hstack([np.array(D) / scale, np.ones((len(D), 1))])
        Y = np.array(Y)
        A, *_ = np.linalg.lstsq(X, Y, rcond=None)
        resp = (Y - Y.mean(axis=0)) / scale
        res = (Y - X @ A) / scale
        misfit = float(np.sqrt((res**2).sum() / max((resp**2).sum(), 1e-300)))
        J = (A[:n] / scale[:, None]).T
        if best is None or misfit < best.misfit:
            best = LoopReturnMap(names, J, np.linalg.eigvals(J), 0.0, size, misfit)
        if misfit <= linear:
            break
    best.apex_error = float(model.foot_height(first.x[:3]) - traj.clearance)
    s0 = optimal_section(traj, names) + (0.0 if start is None else np.asarray(start, float))
    best.start = s0 - optimal_section(traj, names)
    eps = np.array([EPS[name] for name in names])
    best.start_residual = float(np.max(np.abs(_section(model, names, first) - s0) / eps))
    return best


def optimal_section(traj: TrajectoryFile, names) -> np.ndarray:
    """The optimal apex's section (the time since touchdown its own)."""
    extra = {TAU: traj.tau_apex, REG: 0.0}
    return np.array(
        [extra[n] if n in extra else traj.apex_state[STATE_NAMES.index(n)] for n in names]
    )


def loop_at(model, traj, names, start, kp=0.0, kd=0.0, delay=0, controller=None) -> NodeLoop:
    """The loop started at the section offset ``start`` from the optimal apex (None: there)."""
    loop = NodeLoop(model, traj, kp, kd, delay, controller=controller)
    if start is not None:
        loop.kick(*_kick_of(model, names, np.asarray(start, float)))
    return loop


def loop_fixed_point(
    model: HopperModel,
    traj: TrajectoryFile,
    rm: LoopReturnMap,
    kp=0.0,
    kd=0.0,
    delay=0,
    iterations: int = 6,
    tol: float = 0.5,
    controller: ControllerConfig | None = None,
) -> tuple[np.ndarray, float]:
    """The sampled loop's fixed point on its apex section, by shooting: Newton steps on
    ``P(s) - s`` from the optimal apex with the map's Jacobian ``rm`` (least squares: a
    neutral direction, eigenvalue 1, is left where it is). Returns the section offset from
    the optimal apex and the residual of one hop from there, in steps EPS (max over the
    section); stops below ``tol`` steps (the loop's sampling roughness is a few tenths)."""
    names = rm.names
    eps = np.array([EPS[n] for n in names])
    s_opt = optimal_section(traj, names)
    A = (rm.jacobian - np.eye(len(names))) * eps[None, :] / eps[:, None]  # in steps EPS
    d = np.zeros(len(names))
    best = (d.copy(), np.inf)
    for _ in range(iterations):
        try:
            loop = loop_at(model, traj, names, d, kp, kd, delay, controller)
            r = (_section(model, names, loop.next_apex()) - (s_opt + d)) / eps
        except RuntimeError:
            break
        size = float(np.max(np.abs(r)))
        if size < best[1]:
            best = (d.copy(), size)
        if size < tol:
            break
        step, *_ = np.linalg.lstsq(A, -r, rcond=1e-3)
        d = d + step * eps
    return best


def error_ratios(
    model: HopperModel,
    traj: TrajectoryFile,
    rm: LoopReturnMap,
    kp=0.0,
    kd=0.0,
    delay=0,
    size: float | None = None,
    hops: int = 6,
    floor: float = 0.2,
    cap: float = 20.0,
    min_hops: int = 3,
    agree: float = 0.05,
    controller: ControllerConfig | None = None,
) -> dict:
    """Direct multi-hop check of the dominant eigenvalue: the loop started at the point the
    map was linearized at (``rm.start``: its fixed point) kicked along the dominant
    eigenvector (``size`` map steps :data:`EPS` in its largest component; default the map's
    fit size) one way and the other, for ``hops`` hops: half the difference of the two runs'
    sections cancels what the loop does unkicked (its sampling roughness) and the even
    orders of its nonlinearity. The kick's mode is read from it through the left
    eigenvector (the other modes drop out); the ratios of its successive values are the
    eigenvalue's modulus, hop by hop, while the run stays linear.

    Returns the apex body height differences (half) [m], the mode's ratios hop by hop, the first
    hop's ratio, and the growth over the first hops whose mode stays between ``floor`` and
    ``cap`` times the kick: ``growth`` = (|mode_K| / |mode_0|)^(1/K) over those K hops, the
    check of the eigenvalue when K >= ``min_hops`` (``checked``), and whether it agrees with
    the fitted modulus within ``agree`` (relative)."""
    lam, V = np.linalg.eig(rm.jacobian)
    k = int(np.argmax(np.abs(lam)))
    W = np.linalg.inv(V)  # rows: left eigenvectors
    scale = np.array([EPS[n] for n in rm.names])
    v = V[:, k].real
    v = v * (size or rm.size) / np.abs(v / scale).max()
    start = np.zeros(len(rm.names)) if rm.start is None else np.asarray(rm.start, float)
    minus = loop_at(model, traj, rm.names, start - v, kp, kd, delay, controller)
    plus = loop_at(model, traj, rm.names, start + v, kp, kd, delay, controller)
    modes, heights = [complex(W[k] @ v)], []
    for _ in range(hops):
        try:
            a, b = minus.next_apex(), plus.next_apex()
        except RuntimeError:
            break
        e = 0.5 * (_section(model, rm.names, b) - _section(model, rm.names, a))
        heights.append(float(e[0]))
        modes.append(complex(W[k] @ e))
    ratios = [abs(modes[i + 1] / modes[i]) for i in range(len(modes) - 1)]
    m0 = abs(modes[0])
    linear = 0  # hops from the start while the mode stays in the linear range
    while linear < len(ratios) and floor * m0 <= abs(modes[linear + 1]) <= cap * m0:
        linear += 1
    growth = (abs(modes[linear]) / m0) ** (1.0 / linear) if linear else float("nan")
    checked = linear >= min_hops
    return {
        "apex_height_errors_m": heights,
        "ratios": ratios,
        "first_hop_ratio": ratios[0] if ratios else float("nan"),
        "growth": growth,
        "hops_used": linear,
        "checked": checked,
        "agrees": bool(checked and abs(growth - rm.max_modulus) <= agree * rm.max_modulus),
    }


def robot_efficiency(model: HopperModel, traj: TrajectoryFile, passive_loss: float, **loop):
    """The energy of what the robot does over one hop of the loop (apex to apex, the third
    after the start): stance force, flight hold and lock pulse as the zero-order hold applies
    them, with E_elec = sum |I V| dt per period. ``passive_loss`` [J]: the energy a hop loses
    with zero force (the paper's reference). ``loop``: :class:`NodeLoop` arguments."""
    nl = NodeLoop(model, traj, **loop)
    for _ in range(2):
        nl.next_apex()
    log = nl.next_apex(log=True).force_log
    dt = nl.sim.cfg.period
    u, yd, dom = log[:, 1], log[:, 2], log[:, 3]
    p = model.params
    elec = metrics.electrical_power(p, u, yd) * dt
    mech = metrics.mechanical_power(u, yd) * dt
    flight = np.isin(dom, [int(d) for d in Domain if not d.stance])
    e_elec, e_mech = float(elec.sum()), float(mech.sum())
    return {
        "E_elec_J": e_elec,
        "E_elec_flight_J": float(elec[flight].sum()),
        "E_mech_J": e_mech,
        "eta_elec": passive_loss / e_elec if e_elec > 0 else float("nan"),
        "eta_mech": passive_loss / e_mech if e_mech > 0 else float("nan"),
    }


def settled_hop_energy(model: HopperModel, traj: TrajectoryFile, hops: int = 15, **loop):
    """``(energy [J], apex clearance [m])``: the electrical energy, sum |I V| dt per period, of
    the hop after ``hops`` hops of the loop (settled), and the apex it ends at. ``loop``:
    :class:`NodeLoop` arguments."""
    nl = NodeLoop(model, traj, **loop)
    for _ in range(hops):
        nl.next_apex()
    a = nl.next_apex(log=True)
    u, yd = a.force_log[:, 1], a.force_log[:, 2]
    e = float((metrics.electrical_power(model.params, u, yd) * nl.sim.cfg.period).sum())
    return e, float(model.foot_height(a.x[:3]))


def steady_apex(model: HopperModel, traj: TrajectoryFile, hops: int = 20, **loop) -> dict:
    """The loop's apex clearances [m] over ``hops`` hops from the optimal apex and the steady
    value (mean of hops 10-20, or of the second half when fewer)."""
    nl = NodeLoop(model, traj, **loop)
    h = []
    for _ in range(hops):
        try:
            h.append(float(model.foot_height(nl.next_apex().x[:3])))
        except RuntimeError:
            break
    tail = h[9:20] if len(h) >= 20 else h[len(h) // 2 :]
    return {"apex_clearance_m": h, "steady_m": float(np.mean(tail)) if tail else float("nan")}


def with_constant_hold(traj: TrajectoryFile) -> TrajectoryFile:
    """The same profile with the constant hold in place of the least pull in the locked
    flights (for comparison: what a constant hold costs)."""
    hop = traj.hop
    k = hop.touchdown_phase
    out = copy.copy(traj)
    out.u = traj.u.copy()
    t0 = 0.0
    for i in list(range(k, len(hop.phases))) + list(range(k)):
        p = hop.phases[i]
        if not p.actuated and p.domain.locked and not p.domain.stance:
            out.u[(traj.tau >= t0) & (traj.tau < t0 + p.duration)] = traj.hold_force
        t0 += p.duration
    out.u[-1] = out.u[-2]
    return out


def trajectory_of(hop, model: HopperModel) -> TrajectoryFile:
    """An optimal hop as the controller loads it (written to a file and read back, so the
    loop plays exactly what a node would)."""
    import tempfile
    from pathlib import Path

    from hopper_control.trajectory_file import load_trajectory, save_trajectory

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "hop.npz"
        save_trajectory(path, hop, model)
        return load_trajectory(path, model.params)
