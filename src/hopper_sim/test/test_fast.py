"""The compiled kernel against the Python integrator it mirrors: the same events at the same
times and the same states, for whole runs, for the node's period-by-period stepping and for a
batch of robots with different parameters (bit for bit the scalar kernel); the kernel's
truncated Taylor steps."""

import math

import numpy as np
import pytest
import scipy.linalg

from hopper_description.model import Domain, HopperModel
from hopper_description.parameters import default_params
from hopper_sim import kernel
from hopper_sim.fast import FastSimulator, simulate_batch, tables
from hopper_sim.hybrid import HybridSimulator, ZeroOrderHold, _Flow, apex_state

PERIOD = 1e-3


def pulses(n, seed, touchdown=0.2527):
    """Held forces over n periods: a hold in flight, random half-sine pulses after touchdown,
    random steps (every kind of event of the model, the mover's bouncing included)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    tau = (t - touchdown) % 0.58
    amp = rng.uniform(100.0, 250.0)
    f = np.where(tau < 0.05, amp * np.sin(np.pi * tau / 0.05), rng.uniform(-60.0, 0.0))
    return f + rng.normal(0.0, 15.0, n)


@pytest.mark.parametrize("name,seed", [("double", 0), ("double", 1), ("single", 2)])
def test_kernel_run_equals_the_python_integrator(name, seed):
    model = HopperModel(default_params(name))
    x0 = apex_state(model, 0.3)
    forces = pulses(1800, seed)
    fast = FastSimulator(model, x0).run(ZeroOrderHold(forces, PERIOD), 1.8)
    ref = HybridSimulator(model, x0).run(ZeroOrderHold(forces, PERIOD), 1.8)
    assert [e.kind for e in fast.events] == [e.kind for e in ref.events]
    assert len(ref.events) > 20 and len(ref.events_of("touchdown")) >= 2
    for a, b in zip(fast.events, ref.events, strict=True):
        assert abs(a.t - b.t) < 1e-9 and a.domain_after == b.domain_after
        np.testing.assert_allclose(a.x_plus, b.x_plus, atol=1e-9)
        assert a.energy_loss == pytest.approx(b.energy_loss, abs=1e-9)
    assert len(fast.t) == len(ref.t)
    np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)
    np.testing.assert_array_equal(fast.domain, ref.domain)
    np.testing.assert_allclose(fast.u, ref.u, atol=1e-12)


def test_node_stepping_equals_the_python_integrator():
    """Period by period, as the simulator node steps: events, hop count, touchdown time."""
    model = HopperModel(default_params("double"))
    x0 = apex_state(model, 0.3)
    fast, ref = FastSimulator(model, x0), HybridSimulator(model, x0)
    for k, u in enumerate(pulses(1500, 3)):
        ea, eb = fast.advance(u, PERIOD, record=False), ref.advance(u, PERIOD, record=False)
        assert [e.kind for e in ea] == [e.kind for e in eb], k
        assert fast.domain == ref.domain and fast.hops == ref.hops
    np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)
    assert fast.t == pytest.approx(ref.t, abs=1e-12)
    assert fast.t_touchdown == pytest.approx(ref.t_touchdown, abs=1e-9)
    assert fast.hops == ref.hops >= 2


def test_a_batch_of_different_robots_equals_each_run_alone():
    base = default_params("double")
    sets = [
        base,
        base.replace(k_p=0.8 * base.k_p, c_s=1.5 * base.c_s),
        base.replace(m_mover=1.05 * base.m_mover, k_s=0.9 * base.k_s),
        default_params("single"),
    ]
    models = [HopperModel(p) for p in sets]
    x0s = [apex_state(m, 0.3) for m in models]
    forces = pulses(800, 4)
    x, t, domain, hops, apex_z, status = simulate_batch(models, x0s, forces, PERIOD, max_apex=1)
    assert (status == 0).all()
    for i, m in enumerate(models):
        sim = HybridSimulator(m, x0s[i])
        ref = sim.run(ZeroOrderHold(forces, PERIOD), 0.8, max_apex=1)
        apex = ref.events_of("apex")[0]
        assert t[i] == pytest.approx(apex.t, abs=1e-9)
        assert apex_z[i, 0] == pytest.approx(apex.x_minus[0], abs=1e-9)
        np.testing.assert_allclose(x[i], ref.x[-1], atol=1e-9)
        assert hops[i] == sim.hops >= 1 and domain[i] == int(apex.domain_after)
    # the one row of forces above, shared, is a row per robot; other row counts are refused
    rows = simulate_batch(models, x0s, np.tile(forces, (4, 1)), PERIOD, max_apex=1)
    shared = (x, t, domain, hops, apex_z, status)
    assert all((a == b).all() for a, b in zip(rows, shared, strict=True))
    with pytest.raises(ValueError, match="forces: 2 rows for 4 robots"):
        simulate_batch(models, x0s, np.stack([forces, forces]), PERIOD, max_apex=1)


def test_the_batch_lanes_end_bit_for_bit_where_each_robot_alone_does():
    """More robots than a block has lanes, each its own parameters and forces, over several
    hops: the vector fast period and the lanes refilling as robots finish change no bit of
    what the scalar kernel gives each robot alone."""
    rng = np.random.default_rng(5)
    base = default_params("double")
    names = ("k_p", "k_s", "c_b", "c_p", "c_s", "m_body", "m_mover", "m_foot")
    models = [
        HopperModel(base.replace(**{k: getattr(base, k) * rng.uniform(0.9, 1.1) for k in names}))
        for _ in range(2 * kernel.LANES + 3)
    ]
    models[4] = HopperModel(default_params("single"))
    x0s = [apex_state(m, rng.uniform(0.2, 0.4)) for m in models]
    forces = np.array([pulses(1500, 10 + i) for i in range(len(models))])
    max_apex = 2
    x, t, domain, hops, apex_z, status = simulate_batch(models, x0s, forces, PERIOD, max_apex)
    assert (status == 0).all()
    for i, m in enumerate(models):
        alone = FastSimulator(m, x0s[i])
        alone.run(ZeroOrderHold(forces[i], PERIOD), 1.5, max_apex=max_apex)
        apexes = [e.x_minus[0] for e in alone.events if e.kind == "apex"]
        assert len(apexes) == max_apex
        assert t[i] == alone.t and (x[i] == alone.x).all()
        assert list(apex_z[i]) == apexes and hops[i] == alone.hops
        assert domain[i] == alone.domain.value


@pytest.mark.parametrize("name", ["double", "single"])
def test_the_taylor_terms_of_a_step_keep_the_series_exact(name):
    """A step takes only the Taylor terms its length needs (fewer than all for a period) and
    lands where the whole series does, in every domain; the whole series is the exponential
    of the flow (its rows of q come from those of q')."""
    model = HopperModel(default_params(name))
    tb = tables(model, PERIOD)
    rng = np.random.default_rng(3)
    out_part, out_full = np.zeros(kernel.NX), np.zeros(kernel.NX)
    work = np.zeros((kernel.WORK_ROWS, kernel.NTAY))
    tay = tb[kernel.TAY][None]
    for d in range(6):
        hm = tb[kernel.HMAX][d]
        A_bar = _Flow(model, Domain(d + 1), 0.0, 0.0).A_bar
        assert kernel._terms(hm, PERIOD) < kernel.NTAY
        for tau in (1e-7, 1e-4, PERIOD, hm):
            nt = kernel._terms(hm, tau)
            rho_tau = kernel.MAX_RHO_H * tau / hm
            assert rho_tau**nt / math.factorial(nt) < kernel.TAYLOR_TOL
            for _ in range(20):
                X = np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 2, 3), rng.normal(0, 200), 0, 1]
                kernel._state_at(tay, 0, d, X, tau, out_part, nt, work)
                kernel._state_at(tay, 0, d, X, tau, out_full, kernel.NTAY, work)
                scale = np.abs(out_full[:6]).max()
                np.testing.assert_allclose(out_part[:6], out_full[:6], rtol=0, atol=1e-15 * scale)
                exact = scipy.linalg.expm(A_bar * tau) @ X
                np.testing.assert_allclose(out_full, exact, rtol=0, atol=1e-14 * scale)


def test_the_guard_coefficients_are_the_python_paths():
    """_coef: the first nt Taylor coefficients of every guard of every domain along the
    expansion of the state, as the Python integrator's guard Taylor rows give them (du/dt
    not zero, to hold its term too); the rest zero."""
    model = HopperModel(default_params("double"))
    tb = tables(model, PERIOD)
    tay, gr = tb[kernel.TAY][None], tb[kernel.GR][None]
    rng = np.random.default_rng(4)
    out = np.full(kernel.NTAY, np.nan)
    work = np.zeros((kernel.WORK_ROWS, kernel.NTAY))
    for d in range(6):
        flow = _Flow(model, Domain(d + 1), 0.0, 0.0)
        for g in range(int(tb[kernel.NG][d])):
            for nt in (1, 2, 7, 14, kernel.NTAY):
                X = np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 2, 3), rng.normal(0, 200, 2), 1]
                kernel._state_at(tay, 0, d, X, 0.0, np.zeros(kernel.NX), nt, work)  # expands
                kernel._coef(gr, 0, d, g, X, work, out, nt)
                want = flow.RT[g] @ X
                # rounding of sums of products as large as |row| |A_bar^m / m!| |X| each
                scale = np.abs(flow.R[g]) @ np.abs(flow.T) @ np.abs(X)
                assert (np.abs(out[:nt] - want[:nt]) <= 1e-14 * scale[:nt]).all(), (out, want)
                assert (out[nt:] == 0.0).all()


def test_a_guard_at_zero_that_the_bound_keeps_positive_has_no_zero_on_the_scan():
    """_stays_positive (the bound that spares _reentry its scan) never says "positive" where
    the scan finds a point <= 0, and it does say so where the leading term dominates."""
    rng = np.random.default_rng(5)
    h, taken = PERIOD, 0
    for _ in range(4000):
        j = int(rng.integers(1, 5))
        c = np.zeros(kernel.NTAY)
        c[0] = rng.uniform(-1e-9, 1e-9) * rng.choice([0.0, 1.0])
        c[1:j] = rng.normal(0, 1e-12, j - 1) / h ** np.arange(1, j)
        c[j] = rng.uniform(1e-3, 10.0) / h**j * 1e-6
        top = int(rng.integers(j + 1, kernel.NTAY))
        growth = 10.0 ** rng.uniform(-2, 1.5)  # the terms above the lead, against it
        c[j + 1 : top] = rng.normal(0, 1, top - j - 1) * c[j] * growth / h ** np.arange(1, top - j)
        if kernel._stays_positive(c, j, h):
            taken += 1
            assert kernel._first_nonpositive(c, 0, h) == 0, (j, c)
    assert 1000 < taken < 3900  # both answers occur
