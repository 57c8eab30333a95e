"""Energy metrics of the actuator, ROS-free: motor electrics and per-hop work (one definition
for the offline analysis, the Poincare monitor and the bag analysis).

The motor is a force source ``u = k_f I`` with back-EMF: ``V = R I + k_e y'``, so the
electrical power is ``I V``; the mechanical power delivered on the mover is ``u y'``. Energies
are integrals of the absolute powers (the paper's E_mech = int |u y'| dt, E_elec = int |I V| dt).
"""

from __future__ import annotations

import numpy as np

from .parameters import HopperParams


def motor_current(params: HopperParams, u):
    """Current [A] of a motor force [N]."""
    return np.asarray(u) / params.motor_k_force


def motor_voltage(params: HopperParams, u, yd):
    """Terminal voltage [V] at force u [N] and mover velocity y' [m/s] relative to the body."""
    return params.motor_resistance * motor_current(params, u) + params.motor_k_emf * np.asarray(yd)


def mechanical_power(u, yd):
    """|u y'| [W]."""
    return np.abs(np.asarray(u) * np.asarray(yd))


def electrical_power(params: HopperParams, u, yd):
    """|I V| [W]."""
    return np.abs(motor_current(params, u) * motor_voltage(params, u, yd))


def mechanical_energy(t, u, yd) -> float:
    """int |u y'| dt [J] over samples at times t [s] (trapezoidal)."""
    return float(np.trapezoid(mechanical_power(u, yd), t)) if len(t) > 1 else 0.0


def electrical_energy(params: HopperParams, t, u, yd) -> float:
    """int |I V| dt [J] over samples at times t [s] (trapezoidal)."""
    return float(np.trapezoid(electrical_power(params, u, yd), t)) if len(t) > 1 else 0.0


class HopWork:
    """Running per-hop peak force [N] and mechanical work [J] over control periods (a
    rectangle rule on the zero-order-held force); ``close()`` returns them and starts anew."""

    def __init__(self):
        self.peak = 0.0
        self.work = 0.0

    def add(self, u: float, yd: float, dt: float):
        self.peak = max(self.peak, abs(u))
        self.work += abs(u * yd) * dt

    def close(self) -> tuple[float, float]:
        out = (self.peak, self.work)
        self.peak = self.work = 0.0
        return out
