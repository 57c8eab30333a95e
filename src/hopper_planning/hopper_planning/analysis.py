"""Offline analysis of optimal hops (ROS-free): playback in the simulator, efficiency, and the
apex return map with its eigenvalues (paper Sec. III-B, III-C).

Playback is open loop with a time reset at every touchdown: the force is a function of the
time since the latest touchdown; in locked flight the motor holds the mover on its stop with a
small pull (the optimizer's assumption, see :meth:`OptimalHop.hold_force`). Optional PD on y
tracks the optimal y(t) (continuous, exact in the simulator's flows).

The Poincare section is the apex: total vertical momentum zero in flight. Its coordinates are
(z_b, y, delta, y', delta') with z_b' fixed by the zero momentum; when the mover is locked at
the apex, y = y' = 0 and the section is (z_b, delta, delta').
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hopper_control.optimal_hop import OptimalHop
from hopper_description import metrics
from hopper_description.model import STATE_NAMES, HopperModel, S
from hopper_sim.hybrid import HybridSimulator, Playback, ZeroOrderHold

SECTION_FREE = ("z_b", "y", "delta", "yd", "deltad")
SECTION_LOCKED = ("z_b", "delta", "deltad")
STEP = 2.5e-4  # playback grid [s]


def section_names(x_apex) -> tuple[str, ...]:
    return SECTION_LOCKED if abs(x_apex[1]) < 1e-9 and abs(x_apex[4]) < 1e-9 else SECTION_FREE


def to_section(x, names) -> np.ndarray:
    return np.array([x[STATE_NAMES.index(n)] for n in names])


def from_section(model: HopperModel, s, names) -> np.ndarray:
    x = np.zeros(6)
    for n, v in zip(names, s, strict=True):
        x[STATE_NAMES.index(n)] = v
    M0 = model.M[0]
    x[S.ZD_B] = -(M0[1] * x[S.YD] + M0[2] * x[S.DELTAD]) / M0[0]  # zero total momentum
    return x


def playback_for(model: HopperModel, hop: OptimalHop, kp=0.0, kd=0.0, step=STEP):
    """The simulator input that plays the hop back, and the time since touchdown at its apex."""
    hold = hop.hold_force(model)
    _tau, u, y, yd, tau_apex = hop.playback_profile(model, step, hold=hold)
    after = hold if hold else float(u[-1])
    pb = Playback(u, step, y_ref=y, yd_ref=yd, kp=kp, kd=kd, after=after)
    return pb, tau_apex


def next_apex(model, hop, x0, kp=0.0, kd=0.0, pb=None, tau_apex=None, record=False):
    """Simulate from apex state x0 to the next apex under playback; returns (x, trajectory)."""
    if pb is None:
        pb, tau_apex = playback_for(model, hop, kp, kd)
    sim = HybridSimulator(model, x0)
    sim.t_touchdown = -tau_apex  # the apex sits tau_apex after the (virtual) last touchdown
    sim.run(pb, t_end=3.0, max_apex=1, record=record)
    apex = [e for e in sim.events if e.kind == "apex"]
    if not apex:
        raise RuntimeError("no apex within 3 s")
    return apex[-1].x_minus.copy(), (sim.trajectory() if record else None)


def validate(model: HopperModel, hop: OptimalHop) -> dict:
    """Play the optimal force back from the optimal apex: how far is the next apex?"""
    x0 = hop.apex_state
    x1, tr = next_apex(model, hop, x0, record=True)
    kinds = [e.kind for e in tr.events]
    return {
        "apex_position_error_m": float(np.abs(x1[:3] - x0[:3]).max()),
        "apex_velocity_error_mps": float(np.abs(x1[3:] - x0[3:]).max()),
        "clearance_error_m": float(model.foot_height(x1[:3]) - hop.clearance),
        "events": kinds,
    }


@dataclass
class ReturnMap:
    names: tuple[str, ...]
    fixed_point: np.ndarray
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    fixed_point_residual: float

    @property
    def max_modulus(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))


def return_map(model, hop, kp=0.0, kd=0.0, eps=1e-6, fixed_point_iterations=0) -> ReturnMap:
    """Jacobian of the apex-to-apex map by central differences of the simulator.

    The step eps (1e-6 in m and m/s) sits far above the simulator's accuracy (~1e-12) and far
    below the nonlinearity of the hybrid map (events move by eps / velocity ~ 1e-6 s).
    """
    pb, tau_apex = playback_for(model, hop, kp, kd)
    x0 = hop.apex_state
    names = section_names(x0)
    s0 = to_section(x0, names)

    def P(s):
        x1, _ = next_apex(model, hop, from_section(model, s, names), pb=pb, tau_apex=tau_apex)
        return to_section(x1, names)

    # Optional Newton refinement of the fixed point of the simulated map.
    for _ in range(fixed_point_iterations):
        r = P(s0) - s0
        Jm = _jacobian(P, s0, eps, names)
        s0 = s0 - np.linalg.solve(Jm - np.eye(len(s0)), r)
    J = _jacobian(P, s0, eps, names)
    res = float(np.abs(P(s0) - s0).max())
    return ReturnMap(names, s0, J, np.linalg.eigvals(J), res)


def _jacobian(P, s0, eps, names):
    n = len(s0)
    J = np.zeros((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = eps
        if names[i] == "y" and s0[i] < eps:  # y >= 0: one-sided at the stop
            J[:, i] = (P(s0 + d) - P(s0)) / eps
        else:
            J[:, i] = (P(s0 + d) - P(s0 - d)) / (2 * eps)
    return J


def efficiency(model: HopperModel, hop: OptimalHop) -> dict:
    """E_mech = int |u y'| dt and E_elec = int |I V| dt over the optimal hop, and their
    efficiencies against the energy a hop loses with zero force from the same apex."""
    t, x, u, _ = hop.dense(model, 1e-4)
    yd = x[:, S.YD]
    e_mech = metrics.mechanical_energy(t, u, yd)
    e_elec = metrics.electrical_energy(model.params, t, u, yd)
    x0 = hop.apex_state
    sim = HybridSimulator(model, x0)
    sim.run(ZeroOrderHold([], 1e-3), t_end=3.0, max_apex=1, record=False)
    x1 = [e for e in sim.events if e.kind == "apex"][-1].x_minus
    e0 = model.energy(x0[:3], x0[3:]).total
    e1 = model.energy(x1[:3], x1[3:]).total
    loss = e0 - e1
    return {
        "E_mech_J": e_mech,
        "E_elec_J": e_elec,
        "E_loss_passive_J": float(loss),
        "eta_mech": float(loss / e_mech),
        "eta_elec": float(loss / e_elec),
        "F_max_N": hop.f_max,
    }
