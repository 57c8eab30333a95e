import math

import pytest

from hopper_description.actuator import (
    CLAMPED_PEAK,
    DERATED_THERMAL,
    NONFINITE,
    OK,
    ActuatorLimits,
    ThermalModel,
)
from hopper_description.parameters import default_params

P = default_params("double")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_force_becomes_zero_and_is_counted(bad):
    lim = ActuatorLimits(P)
    assert lim.apply(bad, 0.0) == 0.0
    assert lim.verdict == NONFINITE and lim.counts[NONFINITE] == 1


def test_peak_clamp_comes_from_the_parameter_set():
    p = P.replace(f_peak=200.0, f_continuous=50.0)
    lim = ActuatorLimits(p, thermal=False)
    assert lim.limited(1e9) == 200.0 and lim.verdict == CLAMPED_PEAK
    assert lim.limited(-450.0) == -200.0
    assert lim.limited(150.0) == 150.0 and lim.verdict == OK
    assert lim.counts[CLAMPED_PEAK] == 2


def test_sustained_force_is_derated_to_the_continuous_force():
    lim = ActuatorLimits(P)
    t, f = 0.0, 0.0
    while t < 20 * P.motor_thermal_tau:  # ask for the peak far longer than the time constant
        f = lim.apply(P.f_peak, t)
        t += 0.05
    assert f == pytest.approx(P.f_continuous, rel=1e-3)
    assert lim.counts[DERATED_THERMAL] > 0
    assert lim.thermal.theta <= 1.0 + 1e-6
    # After a long rest the full peak is available again.
    lim.apply(0.0, t)
    assert lim.apply(P.f_peak, t + 50 * P.motor_thermal_tau) == P.f_peak


def test_thermal_model_is_exact_for_a_held_force():
    th = ThermalModel(f_peak=450.0, f_cont=75.0, tau=30.0)
    th.update(75.0, 30.0)  # one time constant at the continuous force
    assert th.theta == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    assert th.limit() == 450.0  # below the start of the derating
