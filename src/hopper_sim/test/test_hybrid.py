"""The exact hybrid integrator: invariants, impacts, transitions, and agreement with scipy."""

import numpy as np
import pytest

from hopper_description.model import Domain, HopperModel
from hopper_description.parameters import default_params
from hopper_sim.hybrid import HybridSimulator, Playback, ZeroOrderHold, apex_state, simulate
from hopper_sim.reference import reference_simulate


@pytest.fixture(scope="module")
def model():
    return HopperModel(default_params("double"))


@pytest.fixture(scope="module")
def undamped():
    return HopperModel(default_params("double").replace(c_b=0.0, c_p=0.0, c_s=0.0))


def driven_forces(duration, period=1e-3):
    """A smooth force independent of the state that keeps the robot hopping."""
    t = np.arange(0.0, duration, period)
    return 120.0 * np.sin(2 * np.pi * 1.7 * t)


def test_energy_conserved_in_undamped_flows_and_lost_exactly_at_impacts(undamped):
    m = undamped
    tr = simulate(m, apex_state(m, 0.3), ZeroOrderHold([], 1e-3), 2.0)
    assert len(tr.events_of("touchdown")) >= 2 and len(tr.events_of("lock")) >= 2
    E = np.array([m.energy(x[:3], x[3:]).total for x in tr.x])
    # Split the samples where time does not advance (both sides of every event are
    # recorded at the event time); inside each piece the flow conserves the energy.
    pieces = np.concatenate([[0], np.cumsum(np.diff(tr.t) == 0.0)])
    assert pieces[-1] >= 4
    for k in np.unique(pieces):
        e = E[pieces == k]
        assert np.ptp(e) <= 1e-9 * abs(e).max(), (k, np.ptp(e))
    for ev in tr.events:
        if ev.kind in ("touchdown", "lock"):
            analytic = m.impact_energy_loss(ev.x_minus[3:], _contacts_domain(ev))
            drop = (
                m.energy(ev.x_minus[:3], ev.x_minus[3:]).total
                - m.energy(ev.x_plus[:3], ev.x_plus[3:]).total
            )
            assert drop == pytest.approx(analytic, rel=1e-9, abs=1e-12)
            assert ev.energy_loss == pytest.approx(analytic, rel=1e-9, abs=1e-12)


def _contacts_domain(ev):
    # The reset map of an impact uses every contact closed at that instant.
    before = Domain(ev.domain_before)
    if ev.kind == "touchdown":
        return Domain.STANCE_LOCKED if before.locked else Domain.STANCE_FREE
    return Domain.STANCE_LOCKED if before.stance else Domain.FLIGHT_LOCKED


def test_lock_conserves_momentum_of_mover_and_body(model):
    p = model.params
    tr = simulate(model, apex_state(model, 0.3), ZeroOrderHold(driven_forces(3.0), 1e-3), 3.0)
    locks = tr.events_of("lock")
    assert len(locks) >= 3

    def p_bm(x):
        return p.m_body * x[3] + p.m_mover * (x[3] - x[4])

    for ev in locks:
        assert p_bm(ev.x_plus) == pytest.approx(p_bm(ev.x_minus), rel=1e-12, abs=1e-12)
        assert ev.x_plus[1] == 0.0 and ev.x_plus[4] == pytest.approx(0.0, abs=1e-14)


def test_foot_stays_on_ground_and_ground_force_nonnegative(model):
    tr = simulate(model, apex_state(model, 0.3), ZeroOrderHold(driven_forces(3.0), 1e-3), 3.0)
    stance = np.isin(tr.domain, [3, 4])
    assert stance.sum() > 100
    foot = tr.x[stance, 0] + tr.x[stance, 2] - model.params.l_leg
    assert np.abs(foot).max() <= 1e-9
    foot_v = tr.x[stance, 3] + tr.x[stance, 5]
    assert np.abs(foot_v).max() <= 1e-9
    forces = [
        model.ground_reaction_force(x[:3], x[3:], u, Domain(d))
        for x, u, d in zip(tr.x[stance], tr.u[stance], tr.domain[stance], strict=True)
    ]
    assert min(forces) >= -1e-9
    # The mover never passes its hardstop.
    assert tr.x[:, 1].min() >= -1e-12


def test_agrees_with_scipy_solve_ivp_over_ten_hops(model):
    forces = driven_forces(4.0)
    x0 = apex_state(model, 0.3)
    tr = simulate(model, x0, ZeroOrderHold(forces, 1e-3), 4.0)
    ts, xs, evs = reference_simulate(model, x0, forces, 1e-3, 4.0)
    assert tr.events[-1].hop >= 10
    assert [e.kind for e in tr.events] == [e[1] for e in evs]
    np.testing.assert_allclose([e.t for e in tr.events], [e[0] for e in evs], atol=1e-7)
    # Positions at the common grid points.
    grid = np.round(np.arange(1, 4000) * 1e-3, 12)
    a = _last_at(tr.t, grid)
    b = _last_at(ts, grid)
    assert np.abs(tr.x[a, :3] - xs[b, :3]).max() <= 1e-6


def _last_at(t, grid):
    idx = np.searchsorted(np.round(t, 12), grid, side="right") - 1
    assert np.allclose(t[idx], grid, atol=1e-12)
    return idx


def test_zero_force_drop_comes_to_rest_on_its_springs(model):
    p = model.params
    tr = simulate(model, apex_state(model, 0.2), ZeroOrderHold([], 1e-3), 20.0)
    x = tr.x[-1]
    assert Domain(tr.domain[-1]).stance
    assert np.abs(x[3:]).max() < 1e-4
    np.testing.assert_allclose(x[1], p.m_mover * p.g / p.k_p, rtol=1e-3)
    np.testing.assert_allclose(x[2], (p.m_body + p.m_mover) * p.g / p.k_s, rtol=1e-3)


def test_every_transition_in_any_order(model):
    """Touchdown with mover free or locked (D1->D3 direct), lock in flight and in stance,
    lift-off from either stance domain, unlock in flight and in stance."""
    seen = set()
    x0 = apex_state(model, 0.3)
    # A small pull (3 N) holds the mover on its stop through the first touchdown (~0.2527 s);
    # the stance then pulls it off the stop at once: D1 -> D3 directly.
    f = np.zeros(3000)
    f[:300] = -3.0
    f[300:3000] = driven_forces(2.7)
    for forces in (f, driven_forces(3.0), -driven_forces(3.0)):
        tr = simulate(model, x0, ZeroOrderHold(forces, 1e-3), 3.0)
        seen |= {(int(e.domain_before), int(e.domain_after)) for e in tr.events}
    for pair in [(1, 3), (2, 3), (2, 1), (1, 2), (3, 4), (4, 3), (3, 2), (4, 1)]:
        assert pair in seen, (pair, sorted(seen))


def test_advance_matches_batch_run(model):
    forces = driven_forces(1.0)
    x0 = apex_state(model, 0.3)
    batch = simulate(model, x0, ZeroOrderHold(forces, 1e-3), 1.0)
    sim = HybridSimulator(model, x0)
    for u in forces:
        sim.advance(float(u), 1e-3)
    np.testing.assert_allclose(sim.x, batch.x[-1], atol=1e-10)
    assert [e.kind for e in sim.events] == [e.kind for e in batch.events]


def test_playback_resets_time_at_each_touchdown(model):
    pulse = Playback.from_function(lambda tau: 150.0 * np.sin(np.pi * tau / 0.06), 0.06, 1e-3)
    tr = simulate(model, apex_state(model, 0.3), pulse, 2.0)
    tds = tr.events_of("touchdown")
    assert len(tds) >= 2
    for td in tds:
        i = np.flatnonzero((tr.t > td.t + 0.0299) & (tr.t < td.t + 0.0301))
        assert len(i) and np.allclose(tr.u[i], 150.0, rtol=1e-3), td.t


def test_pd_on_y_in_the_flow_tracks_its_reference(model):
    n = 61
    ref = np.full(n, 0.02)
    pd = Playback(np.zeros(n), 1e-3, y_ref=ref, yd_ref=np.zeros(n), kp=2e4, kd=300.0)
    tr = simulate(model, apex_state(model, 0.3), pd, 0.4)
    td = tr.events_of("touchdown")[0].t
    i = np.flatnonzero((tr.t > td + 0.04) & (tr.t < td + 0.06))
    assert np.abs(tr.x[i, 1] - 0.02).max() < 0.005


def test_unheld_mover_stays_inside_its_travel():
    """Single-spring robot with zero force: nothing holds the mover, it strikes the lower end."""
    m = HopperModel(default_params("single"))
    tr = simulate(m, apex_state(m, 0.3), ZeroOrderHold([], 1e-3), 2.0)
    assert tr.events_of("bottom_strike")
    assert tr.x[:, 1].max() <= m.params.y_stroke + 1e-12
    assert tr.x[:, 1].min() >= -1e-12
    assert {5, 6} & set(np.unique(tr.domain).tolist())
