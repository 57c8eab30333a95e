"""Offline analysis of optimal hops (ROS-free): continuous playback in the simulator and the
efficiency of the optimum (paper Sec. III-B, III-C). The return map of the loop the nodes run
is in :mod:`hopper_planning.closed_loop`.

Playback is open loop with a time reset at every touchdown: the force is a function of the
time since the latest touchdown; in locked flight the motor holds the mover on its stop with
the least pull that does (the optimizer's assumption, see
:func:`hopper_control.optimal_hop.least_pull`). Optional PD on y
tracks the optimal y(t) (continuous, exact in the simulator's flows).

The Poincare section is the apex: total vertical momentum zero in flight. Its coordinates are
(z_b, y, delta, y', delta') with z_b' fixed by the zero momentum; when the mover is locked at
the apex, y = y' = 0 and the section is (z_b, delta, delta').
"""

from __future__ import annotations

import numpy as np

from hopper_control.optimal_hop import OptimalHop
from hopper_description import metrics
from hopper_description.model import HopperModel, S
from hopper_sim.hybrid import HybridSimulator, Playback, ZeroOrderHold

SECTION_FREE = ("z_b", "y", "delta", "yd", "deltad")
SECTION_LOCKED = ("z_b", "delta", "deltad")
STEP = 2.5e-4  # playback grid [s]


def section_names(x_apex) -> tuple[str, ...]:
    return SECTION_LOCKED if abs(x_apex[1]) < 1e-9 and abs(x_apex[4]) < 1e-9 else SECTION_FREE


def playback_for(model: HopperModel, hop: OptimalHop, kp=0.0, kd=0.0, step=STEP):
    """The simulator input that plays the hop back, and the time since touchdown at its apex."""
    _tau, u, y, yd, tau_apex = hop.playback_profile(model, step)
    pb = Playback(u, step, y_ref=y, yd_ref=yd, kp=kp, kd=kd, after=float(u[-1]))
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


def efficiency(model: HopperModel, hop: OptimalHop) -> dict:
    """E_mech = int |u y'| dt and E_elec = int |I V| dt over the optimal hop, and their
    efficiencies against the energy a hop loses with zero force from the same apex."""
    t, x, u, _ = hop.dense(model, 1e-4)
    yd = x[:, S.YD]
    e_mech = metrics.mechanical_energy(t, u, yd)
    e_elec = metrics.electrical_energy(model.params, t, u, yd)
    loss = passive_loss(model, hop.apex_state)
    return {
        "E_mech_J": e_mech,
        "E_elec_J": e_elec,
        "E_loss_passive_J": float(loss),
        "eta_mech": float(loss / e_mech),
        "eta_elec": float(loss / e_elec),
        "F_max_N": hop.f_max,
    }


def passive_loss(model: HopperModel, x0) -> float:
    """Energy [J] a hop from apex state ``x0`` loses with zero motor force (to the next apex):
    the reference of the paper's efficiencies."""
    sim = HybridSimulator(model, np.asarray(x0, float).copy())
    sim.run(ZeroOrderHold([], 1e-3), t_end=3.0, max_apex=1, record=False)
    x1 = [e for e in sim.events if e.kind == "apex"][-1].x_minus
    return float(model.total_energy(x0) - model.total_energy(x1))
