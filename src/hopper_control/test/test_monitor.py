"""The Poincare monitor against a known linear return map, without ROS."""

import numpy as np
import pytest

from hopper_control.monitor import PoincareMonitor


def apex(z):
    x = np.zeros(6)
    x[0] = z
    return x


@pytest.mark.parametrize("lam", [0.9, -0.5])
def test_recovers_the_eigenvalue_and_fixed_point_of_a_known_map(lam):
    z_star = 0.82
    mon = PoincareMonitor(0.3, window=12, min_spread=1e-4)
    z = 0.86  # the transient from an apex off the fixed point gives the fit its spread
    reports = []
    for k in range(14):
        reports.append(mon.on_apex(k, apex(z), z - 0.52, 10.0 + z))
        z = z_star + lam * (z - z_star)
    r = reports[-1]
    assert r.valid, r.condition_number  # (the small ridge term biases by < 1e-4)
    assert r.standard_error < 1e-3  # an exact map: residuals of rounding only
    assert r.eigenvalues[0].real == pytest.approx(lam, abs=1e-4)
    assert r.max_modulus == pytest.approx(abs(lam), abs=1e-4)
    assert r.fixed_point[0] == pytest.approx(z_star, abs=1e-4)
    assert r.apex_error == pytest.approx(r.apex_clearance - 0.3)
    assert r.energy_change == pytest.approx(reports[-1].energy - reports[-2].energy)


def test_not_valid_without_spread():
    mon = PoincareMonitor(0.3, window=8, min_spread=2e-4)
    for k in range(20):
        r = mon.on_apex(k, apex(0.82), 0.3, 10.0)
    assert not r.valid and r.samples_used == 8


def test_sensor_noise_alone_is_not_an_estimate():
    """Apexes on the fixed point plus 0.1 mm of noise: the spread passes ``min_spread`` and the
    regressor is well conditioned, yet the slope is noise. The standard error says so; the same
    noise on a transient off the fixed point gives a valid estimate of the true eigenvalue."""
    rng = np.random.default_rng(3)
    lam, z_star, noise = 0.77, 0.82, 1e-4
    flat = PoincareMonitor(0.3, window=12, min_spread=2e-4)
    moving = PoincareMonitor(0.3, window=12, min_spread=2e-4)
    z = 0.83
    for k in range(13):
        r_flat = flat.on_apex(k, apex(z_star + noise * rng.standard_normal()), 0.3, 10.0)
        r = moving.on_apex(k, apex(z + noise * rng.standard_normal()), 0.3, 10.0)
        z = z_star + lam * (z - z_star)
    assert np.ptp(np.array(flat.samples)) > 2e-4 and r_flat.condition_number < 1e6
    assert r_flat.standard_error > 0.2 and not r_flat.valid, r_flat
    assert r.standard_error < 0.05 and r.valid, r
    assert r.max_modulus == pytest.approx(lam, abs=3 * r.standard_error)


def test_two_coordinate_section_and_per_hop_work():
    A = np.array([[0.5, 0.1], [0.0, -0.3]])
    fixed = np.array([0.8, 0.0])
    mon = PoincareMonitor(0.3, window=6, min_spread=1e-6, section=("z_b", "deltad"))
    s = np.array([0.85, 0.05])
    for k in range(9):
        x = np.zeros(6)
        x[0], x[5] = s
        mon.on_sample(-50.0, 0.2, 1e-3)
        mon.on_sample(30.0, -0.1, 1e-3)
        r = mon.on_apex(k, x, 0.3, 10.0)
        s = fixed + A @ (s - fixed)
    assert r.valid
    assert r.jacobian == pytest.approx(A, abs=1e-3)
    assert sorted(abs(r.eigenvalues)) == pytest.approx([0.3, 0.5], abs=1e-3)
    assert r.fixed_point == pytest.approx(fixed, abs=1e-3)
    # Per-hop peak force and mechanical work of the samples since the previous apex.
    assert r.peak_force == 50.0
    assert r.mechanical_work == pytest.approx(50 * 0.2 * 1e-3 + 30 * 0.1 * 1e-3)


def test_unknown_section_coordinate_is_refused_with_its_name():
    with pytest.raises(ValueError, match="section"):
        PoincareMonitor(0.3, section=("z_b", "zd_b"))
