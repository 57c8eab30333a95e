"""Physics invariants of the hybrid simulator under any admissible input, property-based
(hypothesis): random force sequences within the peak force (zero-order hold), random initial
states and parameter sets within the parameter table's ranges. At every sample the foot stays
at or above the ground and the mover within its stroke (1e-9 m), the active contacts' forces
are compressive, and the energy balance closes: without damping the energy changes by the
motor's work minus the impacts' losses, with damping by no more than that."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hopper_description.model import Domain, HopperModel, S, contacts_of
from hopper_description.parameters import default_params
from hopper_sim.hybrid import HybridSimulator, Playback

TOL = 1e-9  # [m]
PERIOD = 1e-3  # [s]
SETTINGS = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    database=None,
)


def log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def robots(draw, damping=True):
    """A parameter set within the table's ranges (masses, springs, dampings, stroke, peak
    force; log-uniform over the physically meaningful part) and an initial flight state."""
    base = default_params(draw(st.sampled_from(["double", "single"])))
    changes = {
        "m_body": draw(log_uniform(0.05, 20.0)),
        "m_mover": draw(log_uniform(0.05, 20.0)),
        "m_foot": draw(log_uniform(0.01, 5.0)),
        "k_s": draw(log_uniform(100.0, 1e5)),
        "y_stroke": draw(st.floats(0.005, 0.2)),
        "f_peak": draw(log_uniform(10.0, 1e3)),
    }
    changes["f_continuous"] = 0.5 * changes["f_peak"]
    if base.model == "double":
        changes["k_p"] = draw(log_uniform(100.0, 1e5))
    for c in ("c_b", "c_p", "c_s"):
        changes[c] = draw(st.floats(0.0, 20.0)) if damping else 0.0
    if base.model == "single" and damping:
        changes["c_p"] = draw(st.floats(0.0, 20.0))
    p = base.replace(**changes)
    clearance = draw(st.floats(0.0, 0.5))
    y = draw(st.floats(0.0, 1.0)) * p.y_stroke
    yd = draw(st.floats(-1.0, 1.0))
    x0 = np.array([clearance + p.l_leg, y, 0.0, 0.0, yd, 0.0])
    return HopperModel(p), x0


def forces(model, n):
    f = model.params.f_peak
    return st.lists(st.floats(-f, f), min_size=n, max_size=n)


def check_state(model, sim, u):
    x = sim.x
    p = model.params
    assert model.foot_height(x[:3]) >= -TOL, ("foot below the ground", x)
    assert -TOL <= x[S.Y] <= p.y_stroke + TOL, ("mover beyond its stroke", x)
    lam = model.contact_forces(x[:3], x[3:], u, sim.domain)
    for c in contacts_of(sim.domain):
        assert lam[c] >= -1e-6 * max(1.0, p.f_peak), ("tensile contact force", c, lam, x)


def run_periods(model, x0, us):
    sim = HybridSimulator(model, x0)
    e0 = model.total_energy(sim.x)
    work = loss = 0.0
    for u in us:
        y0 = sim.x[S.Y]
        events = sim.advance(u, PERIOD, record=False)
        work += u * (sim.x[S.Y] - y0)  # constant force over the period: exact work on y
        loss += sum(e.energy_loss for e in events)
        check_state(model, sim, u)
    return model.total_energy(sim.x) - e0, work, loss


@SETTINGS
@given(data=st.data())
def test_any_admissible_force_sequence_keeps_the_robot_in_its_state_space(data):
    model, x0 = data.draw(robots())
    us = data.draw(forces(model, 300))
    de, work, loss = run_periods(model, x0, us)
    scale = 1.0 + abs(work) + loss
    assert de <= work - loss + 1e-7 * scale, (de, work, loss)  # dampers only take energy


@SETTINGS
@given(data=st.data())
def test_without_damping_the_energy_balance_closes(data):
    model, x0 = data.draw(robots(damping=False))
    us = data.draw(forces(model, 300))
    de, work, loss = run_periods(model, x0, us)
    scale = 1.0 + abs(work) + loss
    assert abs(de - (work - loss)) <= 1e-7 * scale, (de, work, loss)


def test_alternating_peak_force_never_sends_the_foot_through_the_ground():
    """The case that once let the foot fall to -14.7 m in 3 s: +-450 N alternating each period
    fired a touchdown, the impact left the ground open, and the gap that sat at zero was not
    watched when the foot came back down within the same period."""
    model = HopperModel(default_params("double"))
    sim = HybridSimulator(model, np.array([0.3 + model.params.l_leg, 0, 0, 0, 0, 0]))
    for k in range(3000):
        u = 450.0 if k % 2 else -450.0
        sim.advance(u, PERIOD, record=False)
        check_state(model, sim, u)


@settings(SETTINGS, max_examples=40)
@given(data=st.data())
def test_pd_gains_within_their_declared_ranges_keep_every_sample_physical(data):
    """Continuous playback with a PD loop on the mover (kp up to 1e5 N/m, kd up to 1e4 N s/m,
    the controller's declared ranges) toward a random reference within the stroke, from a
    random flight state: every recorded sample (grid points and both sides of each event)
    keeps the foot above the ground and the mover within its stroke, and every active contact
    force is compressive at the force the loop applies there."""
    model, x0 = data.draw(robots())
    p = model.params
    n = data.draw(st.integers(2, 40))
    forces = data.draw(st.lists(st.floats(-p.f_peak, p.f_peak), min_size=n, max_size=n))
    y_ref = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    kp, kd = data.draw(st.floats(0.0, 1e5)), data.draw(st.floats(0.0, 1e4))
    step = data.draw(st.floats(1e-3, 1e-2))
    playback = Playback(forces, step, y_ref=y_ref * p.y_stroke, kp=kp, kd=kd)
    sim = HybridSimulator(model, x0)
    traj = sim.run(playback, 1.0)
    assert traj.t[-1] >= 1.0 - 1e-9  # the run reached its end
    heights = np.array([model.foot_height(q) for q in traj.q])
    assert heights.min() >= -TOL, ("foot below the ground", heights.min())
    assert traj.q[:, S.Y].min() >= -TOL and traj.q[:, S.Y].max() <= p.y_stroke + TOL
    # The side of a release before it (same instant, the next domain follows) holds the new
    # force on the old contacts: that is where a force turns tensile and the contact opens.
    before = np.append((np.diff(traj.t) == 0) & (np.diff(traj.domain) != 0), False)
    for x, u, d in zip(traj.x[~before], traj.u[~before], traj.domain[~before], strict=True):
        lam = model.contact_forces(x[:3], x[3:], u, Domain(d))
        for c in contacts_of(Domain(d)):
            assert lam[c] >= -1e-6 * max(1.0, p.f_peak, kp * p.y_stroke), ("tensile", c, lam, x)
