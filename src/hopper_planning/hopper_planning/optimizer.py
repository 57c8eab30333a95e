"""Trajectory optimization of one periodic hop (paper Sec. III-A), ROS-free.

Multi-phase direct transcription over a hybrid domain cycle, solved with CasADi + IPOPT:

* one phase per domain visit, ``N`` intervals each, phase durations free;
* the input is piecewise linear on each phase's mesh (zero in unactuated phases), and because
  every flow of the model is linear time-invariant, the defect constraint of an interval is the
  *exact* flow ``X_{k+1} = expm(A_bar h) (X_k, u_k, (u_{k+1}-u_k)/h, 1)`` (the matrix
  exponential as a Taylor polynomial with scaling and squaring, symbolic in ``h``). So the
  transcription has no discretization error of the state; the simulator plays the same
  piecewise-linear force and reproduces the optimum (checked in the tests, not assumed);
* impacts are the model's reset maps between phases, releases are contact forces reaching zero,
  impacts are gaps reaching zero; periodicity apex to apex, the apex being zero total momentum;
* min integral of u^2 (exact for piecewise-linear u), |u| <= f_peak, ranges of motion of y and
  delta, ground force >= 0 in stance, hardstop force >= 0 while locked, gaps >= 0.

The model matrices come from :class:`hopper_description.model.HopperModel`; no second copy of
the equations lives here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hopper_control.optimal_hop import OptimalHop, PhaseSolution
from hopper_description.model import (
    BOTTOM,
    GROUND,
    STOP,
    Domain,
    HopperModel,
    contacts_of,
    domain_of,
)

D1, D2, D3, D4 = Domain.FLIGHT_LOCKED, Domain.FLIGHT_FREE, Domain.STANCE_FREE, Domain.STANCE_LOCKED


def _gap(model: HopperModel, contact: str, x):
    """The model's gap of a contact on CasADi states (columns of x), [m]."""
    c = model.contacts[contact]
    return ca.mtimes(ca.DM(c.row).T, x[:3, :]) + c.offset


def _gap_rate(model: HopperModel, contact: str, x):
    c = model.contacts[contact]
    return ca.mtimes(ca.DM(c.row).T, x[3:6, :])


@dataclass(frozen=True)
class PhaseSpec:
    domain: Domain
    actuated: bool
    intervals: int
    t_min: float
    t_max: float


# Margins that keep the simulated playback on the optimizer's domain sequence (the optimum
# otherwise rides on its bounds, where the slightest deviation of the playback becomes another
# domain sequence): the ground still carries GROUND_MARGIN when the mover locks in stance (lock
# strictly before lift-off), and a mover that never meets its stop keeps Y_MARGIN from its stop
# and BOTTOM_MARGIN from the lower end of its travel (a sampled 1 kHz PD overshoots there).
D4_MIN = 1e-5
GROUND_MARGIN = 2.0  # N
Y_MARGIN = 1e-3  # m
BOTTOM_MARGIN = 5e-3  # m


def _flight(domain, actuated, n=16):
    return PhaseSpec(domain, actuated, n, 0.02, 0.7)


# Hybrid cycles, apex to apex. The first and last phase are the two halves of the flight.
CYCLES: dict[str, tuple[str, tuple[PhaseSpec, ...], str]] = {
    "double_paper": (
        "double",
        (
            _flight(D1, False),
            PhaseSpec(D3, True, 40, 0.01, 0.3),
            PhaseSpec(D4, False, 4, D4_MIN, 0.05),
            _flight(D1, False),
        ),
        "paper's cycle D1->D3->D4->D1: force only in D3, mover locked in flight",
    ),
    "double_flight_lock": (
        "double",
        (
            _flight(D1, False),
            PhaseSpec(D3, True, 40, 0.01, 0.3),
            PhaseSpec(D2, True, 8, 1e-3, 0.2),
            _flight(D1, False),
        ),
        "D1->D3->D2->D1: lift-off with the mover free, actuated, lock in flight",
    ),
    "double_free": (
        "double",
        (
            _flight(D2, True),
            PhaseSpec(D3, True, 40, 0.01, 0.3),
            _flight(D2, True),
        ),
        "D2->D3->D2: the mover never touches its hardstop, actuation also in flight",
    ),
    "single": (
        "single",
        (
            _flight(D2, True),
            PhaseSpec(D3, True, 40, 0.01, 0.3),
            _flight(D2, True),
        ),
        "two-domain cycle D2->D3->D2 of the paper: the motor holds the mover off its stop",
    ),
    "single_lock": (
        "single",
        (
            _flight(D1, False),
            PhaseSpec(D3, True, 40, 0.01, 0.3),
            PhaseSpec(D4, False, 4, D4_MIN, 0.05),
            _flight(D1, False),
        ),
        "D1->D3->D4->D1 for the single-spring robot (the mover reaches its stop in stance)",
    ),
}
PAPER_CYCLE = {"double": "double_paper", "single": "single"}


def _interrupted() -> bool:
    """Whether a SIGINT is what ended the solve (the console guard records it)."""
    from hopper_description.console import interrupted

    return interrupted()


class OptimizationError(RuntimeError):
    """The NLP did not converge; ``report`` holds solver status and constraint violation."""

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


# ---------------------------------------------------------------------------------------------
def _expm_poly(A_bar: np.ndarray, h_max: float):
    """A CasADi function h -> expm(A_bar h), exact to ~1e-16 for 0 <= h <= h_max."""
    rho = float(np.max(np.abs(np.linalg.eigvals(A_bar))))
    squarings = max(0, math.ceil(math.log2(max(rho * h_max, 1e-12) / 0.25)))
    h = ca.SX.sym("h")
    c = h / 2**squarings
    n = A_bar.shape[0]
    term = np.eye(n)
    E = ca.SX(term)
    for m in range(1, 16):
        term = term @ A_bar / m
        E = E + ca.SX(term) * c**m
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return ca.Function("expm", [h], [E])


# ---------------------------------------------------------------------------------------------
def initial_guess(model: HopperModel, phases, clearance: float):
    """A deterministic guess: ballistic flights and a half period of the series spring."""
    p = model.params
    g = p.g
    t_fall = math.sqrt(2 * clearance / g)
    v_td = -g * t_fall
    m_sprung = p.m_body + p.m_mover
    w = math.sqrt((p.k_s + 0.5 * p.k_p) / m_sprung)
    guesses = []
    for i, ph in enumerate(phases):
        n = ph.intervals
        s = np.linspace(0.0, 1.0, n + 1)
        x = np.zeros((n + 1, 6))
        if not ph.domain.stance:
            T = t_fall
            t = s * T
            if i == 0:  # falling from the apex
                x[:, 0] = clearance + p.l_leg - 0.5 * g * t**2
                x[:, 3] = -g * t
            else:  # rising to the apex
                x[:, 0] = p.l_leg + (-v_td) * t - 0.5 * g * t**2
                x[:, 3] = -v_td - g * t
            if not ph.domain.locked:
                x[:, 1] = 0.002
            u = np.zeros(n + 1)
        elif ph.domain == D3:
            T = math.pi / w
            t = s * T
            x[:, 0] = p.l_leg + v_td / w * np.sin(w * t)
            x[:, 3] = v_td * np.cos(w * t)
            x[:, 2] = p.l_leg - x[:, 0]
            x[:, 5] = -x[:, 3]
            x[:, 1] = 0.6 * p.y_stroke * np.sin(w * t)
            x[:, 4] = 0.6 * p.y_stroke * w * np.cos(w * t)
            u = 0.25 * p.f_peak * np.sin(w * t) if ph.actuated else np.zeros(n + 1)
        else:  # D4
            T = 0.002
            x[:, 0] = p.l_leg
            x[:, 3] = -v_td
            x[:, 5] = v_td
            u = np.zeros(n + 1)
        guesses.append((T, x, u))
    return guesses


def solve_hop(
    model: HopperModel,
    clearance: float,
    cycle: str | None = None,
    guess=None,
    max_iter: int = 3000,
    tol: float = 1e-8,
) -> OptimalHop:
    """Solve one periodic hop of the model at a foot clearance [m]; raise OptimizationError."""
    p = model.params
    cycle = cycle or PAPER_CYCLE[p.model]
    model_name, phases, _ = CYCLES[cycle]
    if model_name != p.model:
        raise ValueError(f"cycle {cycle!r} is for the {model_name} model, not {p.model}")
    t_start = time.perf_counter()
    opti = ca.Opti()
    Xs, Us, Ts = [], [], []
    cost = 0
    for i in range(len(phases)):
        X, U, T, phase_cost = _phase(opti, model, phases, i)
        Xs.append(X)
        Us.append(U)
        Ts.append(T)
        if phase_cost is not None:
            cost += phase_cost
    _transitions(opti, model, phases, Xs, Us)
    _apex_to_apex(opti, model, phases, Xs, Us, clearance)
    opti.minimize(cost * 1e-3)
    # Initial guess.
    guess = guess or initial_guess(model, phases, clearance)
    for (T, x, u), X, U, Tv, ph in zip(guess, Xs, Us, Ts, phases, strict=True):
        opti.set_initial(Tv, T)
        opti.set_initial(X, x.T)
        if ph.actuated:
            opti.set_initial(U, np.asarray(u)[None, :])
    sol, report = _solve(opti, max_iter, tol, t_start)
    if not report["success"]:
        raise OptimizationError(
            f"{p.model} {cycle} at clearance {clearance:.3f} m did not converge: "
            f"{report['status']} after {report['iterations']} iterations, constraint "
            f"violation {report['constraint_violation']:.2e}",
            report,
        )
    sols = []
    for X, U, Tv, ph in zip(Xs, Us, Ts, phases, strict=True):
        u = np.asarray(sol.value(U)).reshape(-1) if ph.actuated else np.zeros(ph.intervals + 1)
        sols.append(
            PhaseSolution(
                ph.domain, ph.actuated, float(sol.value(Tv)), np.asarray(sol.value(X)).T, u
            )
        )
    J = float(sol.value(cost))
    J = float(sol.value(cost))
    return OptimalHop(p.model, cycle, clearance, p.hash, sols, J, report)


def _phase(opti, model: HopperModel, phases, i: int):
    """Phase ``i``: its states, force and duration as variables, its exact flow as the defect
    constraints, its path constraints at every node and interval midpoint; ``(X, U, T, cost)``."""
    p, ph = model.params, phases[i]
    cost = None  # an unactuated phase costs nothing
    n = ph.intervals
    X = opti.variable(6, n + 1)
    T = opti.variable()
    U = opti.variable(1, n + 1) if ph.actuated else ca.DM.zeros(1, n + 1)
    opti.subject_to(opti.bounded(ph.t_min, T, ph.t_max))
    h = T / n
    Ab, Lb = model.augmented_flow(ph.domain)
    expm = _expm_poly(Ab, ph.t_max / n)
    E, E_half = expm(h), expm(h / 2)
    slope = (U[:, 1:] - U[:, :-1]) / h
    Xaug = ca.vertcat(X[:, :-1], U[:, :-1], slope, ca.DM.ones(1, n))
    opti.subject_to(X[:, 1:] == ca.mtimes(E[:6, :], Xaug))
    # Path constraints at every node and at the exact midpoint of every interval (the
    # foot's vibration and the mover bulge between nodes).
    Xm = ca.mtimes(E_half[:6, :], Xaug)
    Um = (U[:, :-1] + U[:, 1:]) / 2
    P = ca.horzcat(X, Xm)
    Pu = ca.horzcat(U, Um)
    m_all = 2 * n + 1
    Pnode = ca.vertcat(P, Pu, ca.DM.zeros(1, m_all), ca.DM.ones(1, m_all))
    active = contacts_of(ph.domain)
    for j, c in enumerate(active):
        # Contact forces >= 0. In locked flight the hardstop force is left free (the
        # paper's assumption that the mover stays locked in flight): the foot's vibration
        # makes it swing both ways, and the motor holds the mover with a small pull, which
        # changes no motion while locked; hold_force() reports the pull needed.
        if c == STOP and not ph.domain.stance and not ph.actuated:
            continue
        opti.subject_to(ca.mtimes(ca.DM(Lb[j]).T, Pnode) >= 0)
    if GROUND not in active:
        opti.subject_to(_gap(model, GROUND, P) >= 0)  # foot above the ground
    if STOP in active:
        opti.subject_to(_gap(model, STOP, X[:, 0]) == 0)
        opti.subject_to(_gap_rate(model, STOP, X[:, 0]) == 0)
    else:
        opti.subject_to(_gap(model, STOP, P) >= 0)
        opti.subject_to(_gap(model, BOTTOM, P) >= 0)
        opti.subject_to(_gap(model, BOTTOM, X[:, 1:-1]) >= BOTTOM_MARGIN)
        opti.subject_to(_gap(model, BOTTOM, Xm) >= BOTTOM_MARGIN)
        if not any(d.locked for d in (phases[i - 1].domain, phases[(i + 1) % len(phases)].domain)):
            opti.subject_to(_gap(model, STOP, P) >= Y_MARGIN)
            opti.subject_to(_gap(model, BOTTOM, P) >= BOTTOM_MARGIN)
    opti.subject_to(opti.bounded(p.delta_min, P[2, :], p.delta_max))
    if ph.actuated:
        opti.subject_to(opti.bounded(-p.f_peak, U, p.f_peak))
        cost = ca.sum2(h / 3 * (U[:, :-1] ** 2 + U[:, :-1] * U[:, 1:] + U[:, 1:] ** 2))
    return X, U, T, cost


def _transitions(opti, model: HopperModel, phases, Xs, Us):
    """Between consecutive phases: the impacts' reset maps, the releases where a contact force
    reaches zero, the force continuous where both phases are actuated."""
    for i in range(len(phases) - 1):
        a, b = phases[i], phases[i + 1]
        ca_, cb = set(contacts_of(a.domain)), set(contacts_of(b.domain))
        x_end, x_next = Xs[i][:, -1], Xs[i + 1][:, 0]
        added, removed = cb - ca_, ca_ - cb
        qd_end = x_end[3:]
        if added:
            impact_dom = domain_of(cb | (ca_ & cb) | added)
            Delta = model.reset_map(np.eye(3), impact_dom)  # the plastic impact, eq. (8)
            for c in added:  # the gap closes, closing
                opti.subject_to(_gap(model, c, x_end) == 0)
                opti.subject_to(_gap_rate(model, c, x_end) <= 0)
            opti.subject_to(x_next[:3] == x_end[:3])
            opti.subject_to(x_next[3:] == ca.mtimes(ca.DM(Delta), qd_end))
            if STOP in added and GROUND in cb:  # lock in stance: the ground still pushes
                _, Lb_b = model.augmented_flow(b.domain)
                j = contacts_of(b.domain).index(GROUND)
                u_b = Us[i + 1][0, 0]
                opti.subject_to(
                    ca.mtimes(ca.DM(Lb_b[j]).T, ca.vertcat(x_next, u_b, 0, 1)) >= GROUND_MARGIN
                )
            for c in removed:  # released by the impact: its force must be tensile after it
                dom_all = domain_of(ca_ | added)
                _, Lb = model.augmented_flow(dom_all)
                j = contacts_of(dom_all).index(c)
                u0 = Us[i + 1][0, 0]
                Xa = ca.vertcat(x_next, u0, 0, 1)
                opti.subject_to(ca.mtimes(ca.DM(Lb[j]).T, Xa) <= 0)
        else:
            for c in removed:
                _, Lb = model.augmented_flow(a.domain)
                j = contacts_of(a.domain).index(c)
                Xa = ca.vertcat(x_end, Us[i][0, -1], 0, 1)
                opti.subject_to(ca.mtimes(ca.DM(Lb[j]).T, Xa) == 0)
            opti.subject_to(x_next == x_end)
        if b.actuated and a.actuated:
            opti.subject_to(Us[i + 1][0, 0] == Us[i][0, -1])  # continuous force


def _apex_to_apex(opti, model: HopperModel, phases, Xs, Us, clearance: float):
    """Start at the apex of the given clearance (zero total momentum), end where it started."""
    x0, xN = Xs[0][:, 0], Xs[-1][:, -1]
    Mrow = ca.DM(model.M[0]).T
    opti.subject_to(ca.mtimes(Mrow, x0[3:]) == 0)
    opti.subject_to(_gap(model, GROUND, x0) == clearance)
    opti.subject_to(xN == x0)
    if phases[0].actuated and phases[-1].actuated:
        opti.subject_to(Us[0][0, 0] == Us[-1][0, -1])
    # D1 -> D3 (the paper): the force at touchdown is non-negative.
    for i in range(len(phases) - 1):
        if phases[i].domain == D1 and phases[i + 1].domain == D3:
            opti.subject_to(Us[i + 1][0, 0] >= 0)


def _solve(opti, max_iter: int, tol: float, t_start: float):
    """IPOPT on the problem: ``(solution or the last iterate, report)``."""
    opti.solver(
        "ipopt",
        {"print_time": False},
        {
            "print_level": 0,
            "sb": "yes",
            "max_iter": max_iter,
            "tol": tol,
            "constr_viol_tol": 1e-9,
            "mu_strategy": "adaptive",
        },
    )
    try:
        sol = opti.solve()
        ok = True
    except RuntimeError as e:
        if "KeyboardInterrupt" in str(e):  # IPOPT caught a Ctrl-C: the user's, not a failure
            raise KeyboardInterrupt from None
        sol = opti.debug
        ok = False
    stats = opti.stats()
    if stats.get("return_status") == "NonIpopt_Exception_Thrown" and _interrupted():
        raise KeyboardInterrupt
    it = stats.get("iterations", {})
    report = {
        "status": stats.get("return_status", "unknown"),
        "success": bool(stats.get("success", False)) and ok,
        "iterations": int(stats.get("iter_count", -1)),
        "constraint_violation": float(it["inf_pr"][-1]) if it.get("inf_pr") else float("nan"),
        "wall_s": time.perf_counter() - t_start,
    }
    return sol, report


def guess_from(hop: OptimalHop):
    """An initial guess for a neighbouring clearance from a solved hop (continuation)."""
    return [(ph.duration, ph.x, ph.u) for ph in hop.phases]


def solve_best(model: HopperModel, clearance: float, cycle: str | None = None, guesses=()):
    """Solve from the deterministic guess and every given guess; keep the cheapest success."""
    best, errors = None, []
    for g in (None, *guesses):
        try:
            hop = solve_hop(model, clearance, cycle, guess=g)
        except OptimizationError as e:
            errors.append(e)
            continue
        if best is None or hop.cost < best.cost - 1e-9:
            best = hop
    if best is None:
        raise errors[0]
    return best
