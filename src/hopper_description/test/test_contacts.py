"""The model owns its contacts: gaps, projections, reset maps, all from one definition."""

import numpy as np
import pytest

from hopper_description.model import (
    BOTTOM,
    GROUND,
    STOP,
    Domain,
    HopperModel,
    S,
    closable_contacts,
    contacts_of,
)
from hopper_description.parameters import default_params

M = HopperModel(default_params("double"))
P = M.params
RNG = np.random.default_rng(3)


def test_gaps_are_the_geometry_of_the_robot():
    q = np.array([0.55, 0.02, 0.01])
    g = M.gaps(q)
    # Written out independently: foot sole above the ground, mover below the stop, above bottom.
    assert g[GROUND] == pytest.approx(q[0] + q[2] - P.l_leg)
    assert g[STOP] == pytest.approx(q[1])
    assert g[BOTTOM] == pytest.approx(P.y_stroke - q[1])
    qd = np.array([-1.0, 0.3, 0.2])
    assert M.gap_rates(qd)[GROUND] == pytest.approx(-0.8)
    assert M.gap_rates(qd)[BOTTOM] == pytest.approx(-0.3)
    Q = RNG.normal(size=(5, 6))
    series = M.contacts[GROUND].gap_series(Q)
    assert series == pytest.approx([M.foot_height(x[:3]) for x in Q])


@pytest.mark.parametrize("name", [GROUND, STOP, BOTTOM])
def test_projection_closes_the_gap_moving_only_its_coordinate(name):
    c = M.contacts[name]
    q = RNG.normal(scale=0.1, size=3) + np.array([0.5, 0.03, 0.0])
    q2 = q.copy()
    c.project(q2)
    assert c.gap(q2) == pytest.approx(0.0, abs=1e-15)
    moved = np.flatnonzero(q2 != q)
    assert list(moved) == [c.projected]
    T, t = c.position_projection()
    assert T @ q + t == pytest.approx(q2, abs=1e-15)


@pytest.mark.parametrize("domain", list(Domain))
def test_domain_projection_is_position_projection_and_reset_map(domain):
    x = np.concatenate([[0.5, 0.02, 0.01], RNG.normal(size=3)])
    T, t = M.domain_projection(domain)
    y = T @ x + t
    for c in contacts_of(domain):
        assert M.contacts[c].gap(y[:3]) == pytest.approx(0.0, abs=1e-14)
        assert M.contacts[c].gap_rate(y[3:]) == pytest.approx(0.0, abs=1e-12)
    assert y[3:] == pytest.approx(M.reset_map(x[3:], domain))
    # A plastic impact never adds kinetic energy.
    assert M.kinetic_energy(y[3:]) <= M.kinetic_energy(x[3:]) + 1e-12


def test_closable_contacts():
    assert set(closable_contacts(Domain.FLIGHT_FREE)) == {GROUND, STOP, BOTTOM}
    assert closable_contacts(Domain.FLIGHT_LOCKED) == (GROUND,)  # not the other end of travel
    assert closable_contacts(Domain.STANCE_LOCKED) == ()
    assert set(closable_contacts(Domain.STANCE_FREE)) == {STOP, BOTTOM}


def test_project_snaps_only_nearly_closed_contacts():
    q = np.array([P.l_leg + 1e-10, 5e-10, 0.0])
    snapped = M.project(q, tol=1e-9)
    assert M.foot_height(snapped) == 0.0 and snapped[S.Y] == 0.0
    far = np.array([P.l_leg + 0.1, 0.01, 0.0])
    assert (M.project(far) == far).all()


def test_total_energy_is_the_sum_of_the_energy_terms():
    for _ in range(5):
        x = RNG.normal(scale=0.1, size=6) + np.array([0.5, 0.02, 0.0, 0, 0, 0])
        assert M.total_energy(x) == pytest.approx(M.energy(x[:3], x[3:]).total, rel=1e-12)
