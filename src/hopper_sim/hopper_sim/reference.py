"""A generic reference solution of the same hybrid system with scipy's ``solve_ivp``.

It shares only the model (accelerations, contact forces, reset maps, domain choice) with
:mod:`hopper_sim.hybrid`, not its integration or event location, so agreement between the two
checks the exact integrator; it is also the baseline of the speed benchmark. Zero-order-hold
input: one ``solve_ivp`` call (DOP853 with event functions) per control period and domain.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from hopper_description.model import EVENT_IMPACT as IMPACT
from hopper_description.model import (
    EVENT_RELEASE,
    Domain,
    HopperModel,
    closable_contacts,
    contacts_of,
    domain_of,
)
from hopper_description.model import RELEASE_OF as RELEASE


def _events(model: HopperModel, domain: Domain, u: float, x):
    evs, kinds = [], []
    active = contacts_of(domain)
    for c in closable_contacts(domain):
        evs.append(lambda t, x, c=model.contacts[c]: c.gap(x))
        kinds.append(model.contacts[c].impact)
    for c in active:
        evs.append(lambda t, x, c=c: model.contact_forces(x[:3], x[3:], u, domain)[c])
        kinds.append(RELEASE[c])
    if not domain.stance and model.momentum(x[3:]) > 1e-12:  # apex only while ascending
        evs.append(lambda t, x: model.momentum(x[3:]))
        kinds.append("apex")
    for e in evs:
        e.terminal = True
        e.direction = -1
    return evs, kinds


def reference_simulate(model, x0, forces, period, t_end, rtol=1e-12, atol=1e-13):
    """Simulate with zero-order-hold ``forces`` per ``period``; returns (t, x, events)."""
    x = np.asarray(x0, float).copy()
    domain = model.consistent_domain(x[:3], x[3:], 0.0)
    t = 0.0
    ts, xs, events = [t], [x.copy()], []
    k = 0
    skip_kind = None
    skip_release = None  # a contact just closed by an impact is not released at once
    while t < t_end - 1e-12:
        u = float(forces[k]) if k < len(forces) else 0.0
        t_next = min((k + 1) * period, t_end)
        while t < t_next - 1e-13:
            # A contact force that is tensile at the start (new input): release at once.
            # (also a force at zero that is decreasing: extrapolate it 1 microsecond)
            f = model.contact_forces(x[:3], x[3:], u, domain)
            xd = np.concatenate([x[3:], model.acceleration(x[:3], x[3:], u, domain)])
            x_ahead = x + 1e-6 * xd
            f2 = model.contact_forces(x_ahead[:3], x_ahead[3:], u, domain)
            tensile = [
                c
                for c in contacts_of(domain)
                if c != skip_release
                and (f[c] < -1e-9 or (abs(f[c]) <= 1e-9 and f2[c] < f[c] - 1e-12))
            ]
            if tensile:
                before = domain
                domain = domain_of(set(contacts_of(domain)) - {tensile[0]})
                events.append((t, RELEASE[tensile[0]], before, domain))
                continue

            def rhs(_t, s, domain=domain, u=u):
                return np.concatenate([s[3:], model.acceleration(s[:3], s[3:], u, domain)])

            evs, kinds = _events(model, domain, u, x)
            if skip_kind in kinds:  # the guard that just fired sits at zero: do not re-fire
                i = kinds.index(skip_kind)
                del evs[i], kinds[i]
            skip_kind = None
            sol = solve_ivp(rhs, (t, t_next), x, method="DOP853", rtol=rtol, atol=atol, events=evs)
            t, x = float(sol.t[-1]), sol.y[:, -1].copy()
            ts.append(t)
            xs.append(x.copy())
            skip_release = None
            if sol.status != 1:
                continue
            fired = [i for i, te in enumerate(sol.t_events) if len(te)]
            i = min(fired, key=lambda j: sol.t_events[j][0])
            kind = kinds[i]
            t = float(sol.t_events[i][0])
            x = sol.y_events[i][0].copy()
            before = domain
            if kind in IMPACT:
                c = IMPACT[kind]
                domain, qd = model.impact_domain(x[:3], x[3:], (*contacts_of(before), c), u)
                x[3:] = qd
                model.contacts[c].project(x)
            elif kind != "apex":
                c = EVENT_RELEASE[kind]
                domain = domain_of(set(contacts_of(before)) - {c})
            skip_kind = kind
            skip_release = IMPACT.get(kind)
            events.append((t, kind, before, domain))
            ts.append(t)
            xs.append(x.copy())
        k += 1
    return np.array(ts), np.array(xs), events
