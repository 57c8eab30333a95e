"""Many robots in the sampled control loop at once, compiled (numba): the exact simulator's
kernel, the controller's own playback law (:func:`hopper_control.controller.playback_command`)
and the estimator's touchdown rules (:func:`hopper_control.estimator.predicted_touchdown`,
:func:`~hopper_control.estimator.touchdown_time`), compiled from their source, sensor noise,
an actuation delay and the touchdown detected at the sample of the period it falls in. For
studies over thousands of robots (ROS-free).

Per period of each robot: sample the true state with noise on every coordinate; in flight,
predict the touchdown from the sample with the nominal model's flow (the estimator's rows); at
the first sample in a stance domain (a stance within ``min_flight`` of a lift-off is the same
hop) restart the time since touchdown at the last flight sample extrapolated to the ground;
ask the law for the force of the period it will act in, clamp it to the actuator's peak,
queue it ``delay`` periods, and advance the robot one period with the force due now. The
domain is read from the simulation: the phase estimator's own filter is not in this loop (over
the graph it agrees with the true domain at 99 % of the samples or more). The robot starts at
the trajectory's apex with the last touchdown ``tau_apex`` ago, as the periodic hop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hopper_control import controller as _law
from hopper_control import estimator as _est
from hopper_control.compiled import compiled
from hopper_control.trajectory_file import TrajectoryFile
from hopper_description.actuator import ActuatorLimits
from hopper_description.model import Domain, HopperModel
from hopper_sim import kernel
from hopper_sim.fast import stacked_tables

_interp = compiled(_law._interp)
_profile_command = compiled(_law.profile_command, _interp=_interp)
_playback_command = compiled(_law.playback_command, profile_command=_profile_command)
_since_restart = compiled(_law.since_restart)
_regulate_apex = compiled(_law.regulate_apex)
_predicted_touchdown = compiled(_est.predicted_touchdown)
_touchdown_time = compiled(_est.touchdown_time)

# failure codes of a run
HOPPING, NO_APEX, STALLED = 0, 1, 2
# The stance domains, as the kernel's integers (numba compiles module constants as literals).
STANCE_FREE, STANCE_LOCKED, STANCE_BOTTOM = (
    int(Domain.STANCE_FREE),
    int(Domain.STANCE_LOCKED),
    int(Domain.STANCE_BOTTOM),
)
Profile = _law.Profile


@njit(cache=True, inline="always")
def _measure(X, xm, noise, applied, foot, foot0):
    """The sample as the estimator sees it (``xm``: the state with the sensors' noise, the
    applied force): ``(foot gap [m], its rate [m/s])``."""
    for i in range(3):
        xm[i] = X[i] + noise[0] * np.random.standard_normal()  # noqa: NPY002
        xm[3 + i] = X[3 + i] + noise[1] * np.random.standard_normal()  # noqa: NPY002
    xm[kernel.IU] = applied
    gap = foot[0] * xm[0] + foot[1] * xm[1] + foot[2] * xm[2] + foot0
    rate = foot[0] * xm[3] + foot[1] * xm[4] + foot[2] * xm[5]
    return gap, rate


@njit(cache=True, inline="always")
def _touchdown_ahead(ahead_rows, dom, xm, ahead, gap, period):
    """The estimator's predicted time to touchdown [s] from the sample in flight domain
    ``dom`` (its foot gap 1..J periods ahead, ``ahead_rows``)."""
    for j in range(ahead.shape[0]):
        acc = 0.0
        for i in range(kernel.NX):
            acc += ahead_rows[dom - 1, j, i] * xm[i]
        ahead[j] = acc
    return _predicted_touchdown(ahead, gap, period)


@njit(parallel=True, cache=True)
def _run(tbs, hots, prof, cfg, reg, ahead_rows, x0, noise, delays, seeds, n_hops, apex_out, status):
    (step, u, y_ref, yd_ref, duration, hold, actuated_end, stance_end, tau_apex, locked_before) = (
        prof
    )
    (kp, kd, period, f_peak, standing_restart, max_flight, delay_known, min_flight) = cfg
    (regulated, target, gain, integral_gain, per_metre, scale_min, scale_max, scale0) = reg
    N = len(seeds)
    for n in prange(N):
        # numba's per-thread generator, seeded per robot: a robot's noise does not depend on
        # the thread that runs it (numba has no np.random.Generator)
        np.random.seed(seeds[n])  # noqa: NPY002
        X = np.zeros(kernel.NX)
        for i in range(6):
            X[i] = x0[n, i]
        X[8] = 1.0
        fs, ist = kernel.new_state(0.0, 0)
        ist[kernel.I_DOMAIN] = kernel._consistent_domain(tbs, n, X, 1e-9)
        rt = np.full(4, np.nan)
        rc = np.full(4, -1, np.int64)
        ev_f = np.empty((16, 14))
        ev_i = np.empty((16, 4), np.int64)
        rec = (np.empty(1), np.empty((1, 6)), np.empty(1), np.empty(1, np.int64))
        work = np.empty((kernel.WORK_ROWS, kernel.NTAY))
        xm = np.zeros(kernel.NX)  # the sample, as the estimator sees it
        xm[8] = 1.0
        foot = tbs[kernel.CROW][n, 0]
        foot0 = tbs[kernel.COFF][n, 0]
        queue = np.zeros(4)
        ahead = np.empty(ahead_rows.shape[1])
        d = delays[n]
        ctrl_delay = (d if delay_known else 0) * period
        t_td = -tau_apex
        t_liftoff = -1e9
        prev_stance = False
        tf, zf, vf = np.nan, np.nan, 0.0  # the last flight sample: time, foot gap, velocity
        restart = 0.0
        applied = 0.0
        hops = 0
        last_apex = 0.0
        scale, integral = scale0, 0.0
        # an apex in the period that just ended: the regulator acts now (the start is one)
        apex_seen = True
        k = 0
        status[n] = HOPPING
        while hops < n_hops:
            t = fs[kernel.F_T]
            gap, rate = _measure(X, xm, noise, applied, foot, foot0)
            dom = ist[kernel.I_DOMAIN]
            stance = dom == STANCE_FREE or dom == STANCE_LOCKED or dom == STANCE_BOTTOM
            if stance and not prev_stance and t - t_liftoff >= min_flight:
                t_td = _touchdown_time(tf, zf, vf, t, t) if tf == tf else t
            if prev_stance and not stance:
                t_liftoff = t
            prev_stance = stance
            ttd = np.nan
            if not stance:
                tf, zf, vf = t, gap, rate
            if not stance and t - t_liftoff >= min_flight:  # (the estimator's rule)
                ttd = _touchdown_ahead(ahead_rows, dom, xm, ahead, gap, period)
            if apex_seen and regulated:  # the clearance as sampled just after the apex
                scale, integral = _regulate_apex(
                    gap - target, integral, gain, integral_gain, per_metre, scale_min, scale_max
                )
            apex_seen = False
            tau, restart = _since_restart(t - t_td, stance, restart, duration, standing_restart)
            law = Profile(step, u, y_ref, yd_ref, duration, hold, actuated_end, kp, kd, 0.0,
                          0.0, stance_end, scale)  # fmt: skip
            ff, fb, _src = _playback_command(
                tau, xm[1], xm[4], ttd, ctrl_delay, period, locked_before, law
            )
            f = ff + fb
            f = max(-f_peak, min(f_peak, f)) if math.isfinite(f) else 0.0
            queue[(k + d) % 4] = f
            applied = queue[k % 4]
            k += 1
            if kernel._fast_period(hots, n, applied, period, X, fs, ist, work[1]):
                if fs[kernel.F_T] - last_apex > max_flight:
                    status[n] = NO_APEX
                    break
                continue  # nothing near a guard (most periods): no event
            ist[kernel.I_EVENTS] = 0
            s = kernel._event_period(
                tbs, n, applied, period, X, fs, ist, rt, rc, ev_f, ev_i, rec, False, work, -1
            )  # the fast period above did not take it
            for e in range(ist[kernel.I_EVENTS]):
                if ev_i[e, 0] == kernel.APEX and hops < n_hops:
                    q0, q1, q2 = ev_f[e, 2], ev_f[e, 3], ev_f[e, 4]
                    apex_out[n, hops] = foot[0] * q0 + foot[1] * q1 + foot[2] * q2 + foot0
                    hops += 1
                    last_apex = ev_f[e, 0]
                    apex_seen = True
            if s != kernel.OK:
                status[n] = STALLED
                break
            if fs[kernel.F_T] - last_apex > max_flight:
                status[n] = NO_APEX
                break


def run_loops(
    models: list[HopperModel],
    traj: TrajectoryFile,
    kp: float = 0.0,
    kd: float = 0.0,
    delays=0,
    noise=(0.0, 0.0),
    seeds=None,
    hops: int = 50,
    period: float = 1e-3,
    delay_known: bool = True,
    x0=None,
    max_time_per_hop: float = 3.0,
    traj_params=None,
    regulated: bool = False,
    scale: float = 1.0,
    controller=None,
):
    """Run each robot (its own parameter set, the same trajectory and gains) for ``hops``
    hops. ``delays`` [periods]: 0-3 per robot or one for all; ``noise``: standard deviations of
    the sampled positions [m] and velocities [m/s]; ``seeds``: of each robot's noise (default
    its index); ``delay_known``: the law evaluates the profile that far ahead (as the nodes are
    configured); ``traj_params``: the nominal parameter set of the estimator's prediction and
    of the controller (default the first robot's); ``x0``: the start state (default the
    trajectory's apex); ``regulated``: the apex regulator on (its gains and bounds from
    ``controller``, a :class:`~hopper_control.controller.ControllerConfig`, by default its
    defaults), ``scale``: the stance force's scale of the first hop (the regulator's later).

    Returns ``(apex_clearance (N, hops) [m] (NaN where none), status (N,))``: status 0 hopped
    every hop, 1 no apex within ``max_time_per_hop`` [s], 2 events piled up at one instant."""
    N = len(models)
    tb = stacked_tables(models, period)
    *tbs, hots = tb
    tbs = tuple(tbs)
    d = np.broadcast_to(np.asarray(delays, np.int64), (N,)).copy()
    if (d < 0).any() or (d > 3).any():
        raise ValueError("delays: 0 to 3 periods")
    seeds = np.arange(N, dtype=np.int64) if seeds is None else np.asarray(seeds, np.int64)
    x = np.broadcast_to(np.asarray(traj.apex_state if x0 is None else x0, float), (N, 6)).copy()
    # the law's profile arguments as the controller itself gathers them (step, profiles,
    # duration, hold, end of the actuated part), and whether the mover is locked at touchdown
    nominal = traj_params or models[0].params
    cc = controller or _law.ControllerConfig()
    ctrl = _law.PlaybackController(traj, ActuatorLimits(nominal, thermal=False), cc)
    step, u, y_ref, yd_ref, duration, hold, actuated_end = ctrl._profile[:7]
    prof = (
        float(step), np.ascontiguousarray(u, float), np.ascontiguousarray(y_ref, float),
        np.ascontiguousarray(yd_ref, float), float(duration), float(hold), float(actuated_end),
        float(ctrl.stance_end), float(traj.tau_apex), bool(ctrl.locked_before_touchdown),
    )  # fmt: skip
    f_peak = float(models[0].params.f_peak)  # the robot's motor
    std = _law.ControllerConfig().standing_restart
    ecfg = _est.EstimatorConfig(period=period)
    cfg = (float(kp), float(kd), float(period), f_peak, float(std), float(max_time_per_hop),
           bool(delay_known), float(ecfg.min_flight))  # fmt: skip
    # The estimator's touchdown prediction, of the nominal model (the one the trajectory is
    # for): the foot's gap 1..J periods ahead in each flight domain, rows on the sample.
    pe = _est.PhaseEstimator(HopperModel(nominal), ecfg)
    rows = np.ascontiguousarray(pe._gap_ahead)  # by Domain value - 1 (zero in stance)
    apex = np.full((N, hops), np.nan)
    status = np.zeros(N, np.int64)
    reg = (bool(regulated and ctrl.regulable), float(traj.clearance), float(cc.apex_gain),
           float(cc.apex_integral_gain), float(ctrl.per_metre), float(cc.scale_min),
           float(ctrl.scale_max), float(scale))  # fmt: skip
    _run(tbs, hots, prof, cfg, reg, rows, x, np.asarray(noise, float), d, seeds, hops, apex, status)
    return apex, status
