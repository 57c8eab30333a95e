"""Hybrid model of the vertically constrained moving-mass hopper (paper Sec. II, eq. 1-7).

Coordinates ``q = (z_b, y, delta)`` [m]:

* ``z_b``   height of the body reference above the ground,
* ``y``     deflection of the parallel spring; the mover sits at ``z_b - y - l_mover``, so
  ``y > 0`` means the mover is below its hardstop (spring compressed); the stop is ``y >= 0``,
* ``delta`` deflection of the series spring; the foot sits at ``z_b + delta - l_leg``, so
  ``delta > 0`` means the leg is compressed.

The motor force ``u`` [N] acts between body and mover; ``u > 0`` pushes the mover down.

From the Lagrangian with these explicit positions (:func:`mass_positions_map`):
``M q'' + C q' + K q + G = B u + J_v^T lambda`` with ``M`` of eq. (1),
``C = diag(c_b, c_p, c_s)``, ``K = diag(0, k_p, k_s)``, ``G = (M0 g, -m_m g, m_f g)``, so that
``H = C q' + K q + G`` is the paper's bias vector. Two unilateral contacts:

* ``GROUND``: foot on the ground, ``z_b + delta = l_leg``, row ``[1, 0, 1]``, force >= 0 up,
* ``STOP``: mover on its hardstop, ``y = 0``, row ``[0, 1, 0]``, force >= 0 pushes it down,
* ``BOTTOM``: mover at the lower end of its travel, ``y = y_stroke``, row ``[0, -1, 0]``,
  force >= 0 pushes it up. The paper's cycles never reach it; it keeps a mover that nothing
  holds (zero force on the single-spring robot, a failed controller) inside the body.

Domains (paper Fig. 3) are the four contact sets of ground and hardstop, plus two with the
mover at its lower end (5: flight, 6: stance). Every flow is linear time-invariant.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .parameters import HopperParams


class Domain(IntEnum):
    """Hybrid domains; values are the paper's domain numbers and HopState.DOMAIN_*."""

    FLIGHT_LOCKED = 1  # D1
    FLIGHT_FREE = 2  # D2
    STANCE_FREE = 3  # D3
    STANCE_LOCKED = 4  # D4
    FLIGHT_BOTTOM = 5  # flight, mover at the lower end of its travel
    STANCE_BOTTOM = 6  # stance, mover at the lower end of its travel

    @property
    def stance(self) -> bool:
        return self in (Domain.STANCE_FREE, Domain.STANCE_LOCKED, Domain.STANCE_BOTTOM)

    @property
    def locked(self) -> bool:
        """Mover on its hardstop (y = 0)."""
        return self in (Domain.FLIGHT_LOCKED, Domain.STANCE_LOCKED)

    @property
    def label(self) -> str:
        return {
            1: "flight_locked",
            2: "flight_free",
            3: "stance_free",
            4: "stance_locked",
            5: "flight_bottom",
            6: "stance_bottom",
        }[self.value]


GROUND, STOP, BOTTOM = "ground", "stop", "bottom"
CONTACTS = (GROUND, STOP, BOTTOM)


class S(IntEnum):
    """Named indices of the state ``x = (q, q')`` (a view on the raw arrays)."""

    Z_B = 0  # body height [m]
    Y = 1  # parallel-spring deflection [m] (mover below its hardstop)
    DELTA = 2  # series-spring deflection [m] (leg compressed)
    ZD_B = 3  # [m/s]
    YD = 4  # [m/s]
    DELTAD = 5  # [m/s]


STATE_NAMES = tuple(n.name.lower() for n in S)
# REP-103 joint names of q in sensor_msgs/JointState, in the order of q.
JOINT_NAMES = ("body_height", "mover_deflection", "spring_deflection")


@dataclass(frozen=True)
class Contact:
    """One unilateral contact: its gap ``row @ q + offset`` [m] (closed at 0, open > 0), so the
    gap velocity is ``row @ q'`` and the row is the contact's line of the constraint Jacobian;
    its force acts along the row (>= 0 when compressive). ``projected`` is the coordinate that
    closing the gap moves (the one the contact constrains, not the others)."""

    name: str
    row: np.ndarray
    offset: float
    projected: int
    impact: str  # event when the contact closes (a plastic impact)
    release: str  # event when it opens

    def gap(self, q) -> float:
        return float(self.row @ np.asarray(q)[:3] + self.offset)

    def gap_series(self, qs) -> np.ndarray:
        """Gaps [m] of many states (rows of ``qs``; only the first three columns are used)."""
        return np.asarray(qs)[:, :3] @ self.row + self.offset

    def gap_rate(self, qd) -> float:
        return float(self.row @ np.asarray(qd)[:3])

    def gap_row(self) -> np.ndarray:
        """The gap as a row on the augmented state ``(q, q', u, du/dt, 1)``."""
        r = np.zeros(9)
        r[:3], r[8] = self.row, self.offset
        return r

    def project(self, q) -> None:
        """Close the gap in place by moving the projected coordinate."""
        q[self.projected] -= self.gap(q) / self.row[self.projected]

    def position_projection(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` as an affine map ``q -> T q + t`` (T of shape (3, 3))."""
        i = self.projected
        T, t = np.eye(3), np.zeros(3)
        T[i] = -self.row / self.row[i]
        T[i, i] = 0.0
        t[i] = -self.offset / self.row[i]
        return T, t


# name: (row of the gap on q, coordinate a projection moves, closing event, opening event)
_GEOMETRY = {
    GROUND: ((1.0, 0.0, 1.0), S.DELTA, "touchdown", "liftoff"),
    STOP: ((0.0, 1.0, 0.0), S.Y, "lock", "unlock"),
    BOTTOM: ((0.0, -1.0, 0.0), S.Y, "bottom_strike", "bottom_release"),
}


def make_contacts(params: HopperParams) -> dict[str, Contact]:
    """The three contacts of a parameter set, with their gaps:

    * ``GROUND``: the foot sole above the ground, ``z_b + delta - l_leg``; force up on the foot;
    * ``STOP``: the mover below its hardstop, ``y``; force pushes the mover down;
    * ``BOTTOM``: the mover above the lower end of its travel, ``y_stroke - y``; force up.
    """
    offsets = {GROUND: -params.l_leg, STOP: 0.0, BOTTOM: params.y_stroke}
    return {
        c: Contact(c, np.array(row), offsets[c], int(proj), imp, rel)
        for c, (row, proj, imp, rel) in _GEOMETRY.items()
    }


# Names of the events of each contact: closing (a plastic impact) and opening (a release).
EVENT_IMPACT = {g[2]: c for c, g in _GEOMETRY.items()}
EVENT_RELEASE = {g[3]: c for c, g in _GEOMETRY.items()}
IMPACT_OF = {c: k for k, c in EVENT_IMPACT.items()}
RELEASE_OF = {c: k for k, c in EVENT_RELEASE.items()}


def contacts_of(domain: Domain) -> tuple[str, ...]:
    """Active contacts of a domain, in the order of the rows of its Jacobian (eq. 6)."""
    return {
        Domain.FLIGHT_LOCKED: (STOP,),
        Domain.FLIGHT_FREE: (),
        Domain.STANCE_FREE: (GROUND,),
        Domain.STANCE_LOCKED: (STOP, GROUND),
        Domain.FLIGHT_BOTTOM: (BOTTOM,),
        Domain.STANCE_BOTTOM: (BOTTOM, GROUND),
    }[domain]


def closable_contacts(domain: Domain) -> tuple[str, ...]:
    """Contacts that can close (impact) from a domain: the open ones, except the other end of
    the mover's travel while it sits on one end."""
    active = set(contacts_of(domain))
    return tuple(c for c in CONTACTS if c not in active and not ({c, *active} >= {STOP, BOTTOM}))


def domain_of(contacts) -> Domain:
    c = set(contacts)
    if STOP in c and BOTTOM in c:
        raise ValueError("the mover cannot touch both ends of its travel")
    if GROUND in c:
        if BOTTOM in c:
            return Domain.STANCE_BOTTOM
        return Domain.STANCE_LOCKED if STOP in c else Domain.STANCE_FREE
    if BOTTOM in c:
        return Domain.FLIGHT_BOTTOM
    return Domain.FLIGHT_LOCKED if STOP in c else Domain.FLIGHT_FREE


def mass_positions_map() -> np.ndarray:
    """Rows map q' to the vertical velocities of body, mover and foot (explicit positions)."""
    return np.array([[1.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Energy:
    kinetic: float
    gravity: float
    spring: float

    @property
    def total(self) -> float:
        return self.kinetic + self.gravity + self.spring


class HopperModel:
    """Matrices, constraint forces, reset maps, guards and energies of one parameter set."""

    def __init__(self, params: HopperParams):
        p = params
        self.params = p
        masses = np.array([p.m_body, p.m_mover, p.m_foot])
        T = mass_positions_map()
        self.M = T.T @ np.diag(masses) @ T
        self.Minv = np.linalg.inv(self.M)
        self.C = np.diag([p.c_b, p.c_p, p.c_s])
        self.K = np.diag([0.0, p.k_p, p.k_s])
        self.G = np.array([p.m_total * p.g, -p.m_mover * p.g, p.m_foot * p.g])
        self.B = np.array([0.0, 1.0, 0.0])
        # Constant offsets of the heights of body, mover, foot (gravity potential).
        self._height_offsets = np.array([0.0, -p.l_mover, -p.l_leg])
        self._masses = masses
        self.contacts = make_contacts(p)
        # Gravity potential g m . (T q + offsets) = grav_row . q + grav_0 (explicit positions).
        self._grav_row = p.g * masses @ T
        self._grav_0 = float(p.g * masses @ self._height_offsets)
        self._k_diag = np.diag(self.K).copy()
        # The total energy as one quadratic form on x = (q, q'): 1/2 x^T Q x + g . x + e_0
        # (springs and kinetic in Q, gravity in g, e_0): what a compiled loop evaluates.
        Q = np.zeros((6, 6))
        Q[:3, :3], Q[3:, 3:] = np.diag(self._k_diag), self.M
        g_row = np.zeros(6)
        g_row[:3] = self._grav_row
        self.energy_form = (Q, g_row, self._grav_0)

    # ----------------------------------------------------------------------------------------
    # continuous dynamics
    def H(self, q, qd) -> np.ndarray:
        """Bias vector of eq. (1): C q' + K q + G [N]."""
        return self.C @ qd + self.K @ q + self.G

    def jacobian(self, domain: Domain) -> np.ndarray:
        """Constraint Jacobian J_v (eq. 6); shape (n_contacts, 3)."""
        return self.contact_jacobian(contacts_of(domain))

    def contact_jacobian(self, contacts) -> np.ndarray:
        """Rows of the named contacts; shape (len(contacts), 3)."""
        return np.array([self.contacts[c].row for c in contacts]).reshape(len(contacts), 3)

    def constraint_forces(self, q, qd, u: float, domain: Domain) -> np.ndarray:
        """F_v of eq. (7) (J_v constant, so its time derivative vanishes) [N]."""
        J = self.jacobian(domain)
        if J.shape[0] == 0:
            return np.zeros(0)
        rhs = self.B * u - self.H(q, qd)
        return -np.linalg.solve(J @ self.Minv @ J.T, J @ self.Minv @ rhs)

    def contact_forces(self, q, qd, u: float, domain: Domain) -> dict[str, float]:
        """Named constraint forces: ``ground`` (up on the foot), ``stop`` (down on the mover)."""
        lam = self.constraint_forces(q, qd, u, domain)
        out = {GROUND: 0.0, STOP: 0.0, BOTTOM: 0.0}
        out.update(dict(zip(contacts_of(domain), lam, strict=True)))
        return out

    def ground_reaction_force(self, q, qd, u: float, domain: Domain) -> float:
        return self.contact_forces(q, qd, u, domain)[GROUND] if domain.stance else 0.0

    def acceleration(self, q, qd, u: float, domain: Domain) -> np.ndarray:
        """q'' of eq. (4)-(5) in the given domain [m/s^2]."""
        J = self.jacobian(domain)
        rhs = self.B * u - self.H(q, qd)
        if J.shape[0]:
            rhs = rhs + J.T @ self.constraint_forces(q, qd, u, domain)
        return self.Minv @ rhs

    def affine_flow(self, domain: Domain, kp: float = 0.0, kd: float = 0.0):
        """The flow of a domain as ``x' = A x + b_u u + b_0`` with ``x = (q, q')``.

        ``kp``, ``kd`` close a PD loop on y inside the flow: the motor force is
        ``u - kp*y - kd*y'`` (the reference terms belong in ``u``). Also returns the constraint
        forces as affine maps ``lambda = L_x x + L_u u + L_0``.
        """
        J = self.jacobian(domain)
        n = J.shape[0]
        # Projection onto the constrained accelerations: q'' = P M^-1 (B u - H).
        if n:
            S = np.linalg.inv(J @ self.Minv @ J.T)
            P = np.eye(3) - self.Minv @ J.T @ S @ J
            Lf = -S @ J @ self.Minv  # lambda = Lf (B u - H)
        else:
            P = np.eye(3)
            Lf = np.zeros((0, 3))
        # Generalized force (B u - H) as an affine map of (x, u).
        F_x = np.hstack([-self.K, -self.C])
        F_x[:, 1] -= self.B * kp
        F_x[:, 4] -= self.B * kd
        F_u, F_0 = self.B.copy(), -self.G
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        A[3:, :] = P @ self.Minv @ F_x
        b_u = np.concatenate([np.zeros(3), P @ self.Minv @ F_u])
        b_0 = np.concatenate([np.zeros(3), P @ self.Minv @ F_0])
        return A, b_u, b_0, (Lf @ F_x, Lf @ F_u, Lf @ F_0)

    def augmented_flow(self, domain: Domain, kp: float = 0.0, kd: float = 0.0):
        """The flow on the augmented state ``X = (q, q', u, du/dt, 1)``: ``X' = A_bar X``.

        With a piecewise-linear input, one step of length h is exactly ``expm(A_bar h) X``.
        Also returns the constraint forces as rows on X (``lambda = L_bar X``), with the PD
        part of the motor force included.
        """
        A, b_u, b_0, (L_x, L_u, L_0) = self.affine_flow(domain, kp, kd)
        Ab = np.zeros((9, 9))
        Ab[:6, :6], Ab[:6, 6], Ab[:6, 8] = A, b_u, b_0
        Ab[6, 7] = 1.0
        Lb = np.zeros((len(L_u), 9))
        Lb[:, :6], Lb[:, 6], Lb[:, 8] = L_x, L_u, L_0  # L_x already holds the PD part
        return Ab, Lb

    # ----------------------------------------------------------------------------------------
    # discrete dynamics
    def impulse(self, qd, contacts) -> np.ndarray:
        """Impulses [N s] of a plastic impact onto the contact set (eq. 8)."""
        J = self.contact_jacobian(contacts)
        if J.shape[0] == 0:
            return np.zeros(0)
        return -np.linalg.solve(J @ self.Minv @ J.T, J @ qd)

    def reset_map(self, qd, domain_plus: Domain) -> np.ndarray:
        """Post-impact velocities of eq. (8) with the Jacobian of the domain entered."""
        J = self.jacobian(domain_plus)
        if J.shape[0] == 0:
            return np.array(qd, dtype=float)
        Delta = np.eye(3) - self.Minv @ J.T @ np.linalg.solve(J @ self.Minv @ J.T, J)
        return Delta @ qd

    def domain_projection(self, domain: Domain) -> tuple[np.ndarray, np.ndarray]:
        """Affine map ``x -> T x + t`` of a state onto a domain: positions onto its closed
        contacts (:meth:`Contact.project`), velocities by the plastic reset map."""
        T, t = np.eye(6), np.zeros(6)
        for c in contacts_of(domain):
            Tc, tc = self.contacts[c].position_projection()
            T[:3, :3], t[:3] = Tc @ T[:3, :3], Tc @ t[:3] + tc
        if contacts_of(domain):
            T[3:, 3:] = self.reset_map(np.eye(3), domain)
        return T, t

    def impact_energy_loss(self, qd, domain_plus: Domain) -> float:
        """Kinetic energy lost in the plastic impact, analytically:
        ``1/2 (J q'-)^T (J M^-1 J^T)^-1 (J q'-)`` [J]."""
        J = self.jacobian(domain_plus)
        if J.shape[0] == 0:
            return 0.0
        v = J @ qd
        return 0.5 * float(v @ np.linalg.solve(J @ self.Minv @ J.T, v))

    # ----------------------------------------------------------------------------------------
    # guards (each is positive while its domain is valid)
    def foot_height(self, q) -> float:
        """Height of the foot sole above the ground [m]: touchdown when it reaches 0."""
        return self.contacts[GROUND].gap(q)

    def gaps(self, q) -> dict[str, float]:
        """Distances of the three unilateral contacts [m] (closed at 0)."""
        return {c: k.gap(q) for c, k in self.contacts.items()}

    def gap_rates(self, qd) -> dict[str, float]:
        """Velocities of the three gaps [m/s] (< 0 closing)."""
        return {c: k.gap_rate(qd) for c, k in self.contacts.items()}

    def foot_velocity(self, qd) -> float:
        return self.contacts[GROUND].gap_rate(qd)

    def project(self, q, tol: float = 1e-9) -> np.ndarray:
        """A copy of q with every contact within ``tol`` [m] of closed shut exactly."""
        q = np.array(q, dtype=float)
        for c in (GROUND, STOP, BOTTOM):
            if abs(self.contacts[c].gap(q)) <= tol:
                self.contacts[c].project(q)
                if c == STOP:  # the mover cannot touch both ends
                    break
        return q

    def momentum(self, qd) -> float:
        """Total vertical momentum [kg m/s]; apex where it crosses zero going down."""
        return float(self.M[0] @ qd)

    def mover_height(self, q) -> float:
        return float(q[0] - q[1] - self.params.l_mover)

    # ----------------------------------------------------------------------------------------
    # energy
    def energy(self, q, qd) -> Energy:
        """Kinetic, gravity (heights above the ground) and spring energy [J]."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        heights = mass_positions_map() @ q + self._height_offsets
        return Energy(
            kinetic=self.kinetic_energy(qd),
            gravity=float(self.params.g * self._masses @ heights),
            spring=0.5 * float(q @ self.K @ q),
        )

    def kinetic_energy(self, qd) -> float:
        """1/2 q'^T M q' [J]."""
        return 0.5 * float(qd @ self.M @ qd)

    def total_energy(self, x) -> float:
        """Kinetic + gravity + spring energy [J] of a state x = (q, q'): :meth:`energy` in one
        expression, for a control period."""
        Q, g_row, e_0 = self.energy_form
        x = x[:6]
        return float(0.5 * (x @ Q @ x) + g_row @ x + e_0)

    def power_balance(self, q, qd, u: float) -> tuple[float, float]:
        """(actuator power u*y', damping dissipation q'^T C q') [W]."""
        return float(u * qd[1]), float(qd @ self.C @ qd)

    # ----------------------------------------------------------------------------------------
    # which domain is consistent with a state
    def consistent_domain(self, q, qd, u: float, tol: float = 1e-9) -> Domain:
        """The domain whose contacts are consistent at a state where the gaps are closed.

        A contact is a candidate if its gap is closed (<= tol) and its velocity is not
        separating. Among candidate subsets the one is chosen whose contact forces are all
        compressive and whose released contacts accelerate apart (a small enumeration of the
        linear complementarity problem; at most four subsets).
        """
        gaps = self.gaps(q)
        vel = self.gap_rates(qd)
        cand = [c for c in (STOP, BOTTOM, GROUND) if gaps[c] <= tol and vel[c] <= tol]
        subsets = [()]
        for c in cand:
            subsets += [(*s, c) for s in subsets]
        subsets = [s for s in subsets if not (STOP in s and BOTTOM in s)]
        for subset in sorted(subsets, key=len, reverse=True):
            d = domain_of(subset)
            forces = self.contact_forces(q, qd, u, d)
            if any(forces[c] < -tol for c in subset):
                continue
            acc = self.acceleration(q, qd, u, d)
            gap_acc = self.gap_rates(acc)
            if any(gap_acc[c] < -tol for c in cand if c not in subset):
                continue
            return d
        return domain_of(cand)  # degenerate (all tolerances active): keep every contact

    def impact_domain(self, q, qd, contacts, u: float) -> tuple[Domain, np.ndarray]:
        """Resolve a plastic impact when the given contact(s) close.

        Contacts already active stay candidates; a contact whose impulse would be tensile is
        dropped (it separates). Returns the domain entered and the post-impact velocities.
        """
        active = list(contacts)
        while True:
            lam = self.impulse(qd, active)
            bad = [c for c, li in zip(active, lam, strict=True) if li < -1e-12]
            if not bad:
                break
            active.remove(bad[0])
        qd_plus = self.reset_map(qd, domain_of(active))
        return self.consistent_domain(q, qd_plus, u), qd_plus
