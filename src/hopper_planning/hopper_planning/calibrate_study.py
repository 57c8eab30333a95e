"""Calibration to the paper: the uncertain parameters fitted, within physical bounds, to the
paper's Table I (peak force, mechanical and electrical efficiency of both robots at 0.1-0.5 m:
30 numbers) and its three return-map eigenvalues at 0.3 m.

A bilevel study: each candidate parameter set is one task of ten optimizations (both robots at
five clearances, min int u^2 dt, the paper's cycles) and three return maps of the 1 kHz loop
the nodes run (single open loop, single with PD, double open loop). The single-spring robot is
the same robot without the parallel spring and its damping. Candidates come from a global
Sobol sample of the box, then a local refinement: Levenberg-Marquardt steps on the residuals
in the box's unit coordinates, each step's Jacobian by forward differences, its candidates all
run at once. Every candidate is cached like any study task, so an interrupted calibration
resumes.

Residuals: ``(ours - paper) / paper`` for the 30 numbers of Table I (within 0.1: within 10 %),
``(ours - paper) / 1.5`` for the eigenvalue moduli (within 0.1: within 0.15).
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np

VERSION = "1"
# name: (low, high, unit) of the fitted quantities; the masses as a total and shares
BOUNDS = {
    "m_total": (2.6, 3.4, "kg"),
    "mover_share": (0.45, 0.72, ""),
    "foot_share": (0.04, 0.10, ""),
    "k_p": (4000.0, 16000.0, "N/m"),
    "k_s": (4000.0, 16000.0, "N/m"),
    "c_b": (0.0, 5.0, "N s/m"),
    "c_p": (0.0, 15.0, "N s/m"),
    "c_s": (0.0, 15.0, "N s/m"),
    "motor_k_force": (10.0, 40.0, "N/A"),
    "motor_resistance": (1.0, 5.0, "Ohm"),
    "y_stroke": (0.04, 0.10, "m"),
}
DEFAULT_SETTINGS = {
    "samples": 32,  # global Sobol candidates (a power of two)
    "iterations": 3,  # local refinement steps
    "fit": list(BOUNDS),  # the fitted names (the others stay at the shipped values)
    "clearances": [0.1, 0.2, 0.3, 0.4, 0.5],
    "eigen": True,
    "seed": 0,
}
EIG_SCALE = 1.5  # an eigenvalue residual of 0.1 is 0.15 in |lambda|
FIELDS = ("cost", "max_abs_residual")


def theta_of_params(p) -> dict:
    m = p.m_body + p.m_mover + p.m_foot
    return {
        "m_total": m,
        "mover_share": p.m_mover / m,
        "foot_share": p.m_foot / m,
        **{k: getattr(p, k) for k in BOUNDS if k not in ("m_total", "mover_share", "foot_share")},
    }


def params_of(theta: dict):
    """The double- and single-spring parameter sets of a candidate."""
    from hopper_description.parameters import default_params

    base = default_params("double")
    t = {**theta_of_params(base), **theta}
    m = t["m_total"]
    changes = {k: t[k] for k in BOUNDS if k not in ("m_total", "mover_share", "foot_share")}
    changes.update(
        m_mover=m * t["mover_share"],
        m_foot=m * t["foot_share"],
        m_body=m * (1.0 - t["mover_share"] - t["foot_share"]),
    )
    double = base.replace(**changes)
    single = double.replace(model="single", k_p=0.0, c_p=0.0)
    return double, single


def evaluate(task: dict) -> dict:
    """One candidate: Table I and the eigenvalues of its two robots, and the residuals."""
    from hopper_description.model import HopperModel

    from . import analysis, closed_loop
    from .reproduce import PAPER_EIG, PAPER_TABLE, PD_GAINS, solve_series

    double, single = params_of(task["theta"])
    clearances = [float(h) for h in task["clearances"]]
    table, residuals, errors = {}, {}, []
    hops = {}
    for name, p in (("double", double), ("single", single)):
        model = HopperModel(p)
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # the solver's per-hop lines
                hops[name] = solve_series(model, clearances)
        except Exception as e:  # an unreachable hop is a residual, not a crash
            errors.append(f"{name}: {type(e).__name__}: {e}"[:300])
            hops[name] = {}
        for h in clearances:
            paper = PAPER_TABLE[name][h]
            hop = hops[name].get(h)
            e = analysis.efficiency(model, hop) if hop is not None else None
            ours = (e["F_max_N"], e["eta_mech"], e["eta_elec"]) if e else (math.nan,) * 3
            table[f"{name}_{h:.1f}"] = ours
            for q, o, pv in zip(("F_max", "eta_mech", "eta_elec"), ours, paper, strict=True):
                residuals[f"{name} {h:.1f} {q}"] = (o - pv) / pv if math.isfinite(o) else 1.0
    eig = {}
    if task.get("eigen", True):
        for case, name, gains in (
            ("single_open", "single", {}),
            ("single_pd", "single", PD_GAINS),
            ("double_open", "double", {}),
        ):
            p = single if name == "single" else double
            hop = hops[name].get(0.3)
            lam = math.nan
            if hop is not None:
                model = HopperModel(p)
                try:
                    tf = closed_loop.trajectory_of(hop, model)
                    lam = closed_loop.loop_return_map(model, tf, **gains).max_modulus
                except Exception as e:
                    errors.append(f"{case}: {type(e).__name__}: {e}"[:300])
            eig[case] = lam
            r = (lam - PAPER_EIG[case]) / EIG_SCALE
            residuals[f"|lambda| {case}"] = r if math.isfinite(r) else 1.0
    r = np.array(list(residuals.values()))
    return {
        "table": table,
        "eigenvalues": eig,
        "residuals": residuals,
        "cost": float(r @ r),
        "max_abs_residual": float(np.abs(r).max()),
        "errors": errors,
    }


# ---------------------------------------------------------------------------------------------
# the driver: global sample, then Levenberg-Marquardt in unit coordinates
def _theta(z, names) -> dict:
    return {
        n: round(BOUNDS[n][0] + float(zi) * (BOUNDS[n][1] - BOUNDS[n][0]), 10)
        for n, zi in zip(names, z, strict=True)
    }


def _task(z, names, settings) -> dict:
    return {
        "theta": _theta(z, names),
        "clearances": settings["clearances"],
        "eigen": settings["eigen"],
    }


def drive(settings: dict, out, scheduler, workers, log):
    """Run the calibration; returns every evaluated candidate as a row."""
    from scipy.stats import qmc

    from .study_runner import run_tasks

    names = list(settings["fit"])
    unknown = set(names) - set(BOUNDS)
    if unknown:
        raise SystemExit(f"study calibrate: fit names {sorted(unknown)} unknown; {list(BOUNDS)}")
    k = len(names)
    rows: list[dict] = []

    def run(zs, stage):
        tasks = [_task(z, names, settings) for z in zs]
        res = run_tasks("calibrate", VERSION, tasks, evaluate, out, scheduler, workers, log)
        for r, z in zip(res, zs, strict=True):
            r["z"], r["stage"] = [float(v) for v in z], stage
        rows.extend(res)
        return res

    def residual_vector(r):
        return np.array(list(r["residuals"].values())) if r.get("ok") else None

    # the shipped set and the global sample
    from hopper_description.parameters import default_params

    shipped = theta_of_params(default_params("double"))
    z0 = np.array([(shipped[n] - BOUNDS[n][0]) / (BOUNDS[n][1] - BOUNDS[n][0]) for n in names])
    zs = [np.clip(z0, 0.0, 1.0)]
    n = int(settings["samples"])
    if n > 0:
        zs += list(qmc.Sobol(k, scramble=True, seed=int(settings["seed"])).random(n))
    res = run(zs, "global")
    ok = [(r["cost"], i) for i, r in enumerate(res) if r.get("ok")]
    if not ok:
        return rows
    best = res[min(ok)[1]]
    z, mu, h = np.array(best["z"]), 1e-2, 0.03
    for it in range(int(settings["iterations"])):
        r0 = residual_vector(best)
        steps = []
        for i in range(k):  # forward differences, inward at the box's edge
            zi = z.copy()
            zi[i] += h if z[i] + h <= 1.0 else -h
            steps.append(zi)
        jac_rows = run(steps, f"jacobian {it + 1}")
        J = np.zeros((len(r0), k))
        for i, rr in enumerate(jac_rows):
            ri = residual_vector(rr)
            if ri is not None:
                J[:, i] = (ri - r0) / (steps[i][i] - z[i])
        JtJ, g = J.T @ J, J.T @ r0
        trials = []
        for m in (mu, 10 * mu, 100 * mu):
            dz = np.linalg.solve(JtJ + m * np.diag(np.diag(JtJ) + 1e-12), -g)
            trials.append(np.clip(z + dz, 0.0, 1.0))
        tr = run(trials, f"step {it + 1}")
        cand = [(t["cost"], j) for j, t in enumerate(tr) if t.get("ok")]
        if cand and min(cand)[0] < best["cost"]:
            j = min(cand)[1]
            best, z = tr[j], trials[j]
            mu = mu * 0.3 if j == 0 else mu * (10**j)
            log(f"study calibrate: step {it + 1}: cost {best['cost']:.4f} (mu {mu:.2g})")
        else:
            mu *= 100
            log(f"study calibrate: step {it + 1}: no decrease (mu {mu:.2g})")
    return rows


# ---------------------------------------------------------------------------------------------
def _best(rows):
    ok = [r for r in rows if r.get("ok")]
    return min(ok, key=lambda r: r["cost"]) if ok else None


def answer(rows: list[dict]) -> dict:
    from .reproduce import PAPER_EIG

    best = _best(rows)
    if best is None:
        return {}
    shipped = next((r for r in rows if r.get("ok") and r.get("stage") == "global"), None)
    res = best["residuals"]
    table_ok = all(abs(v) <= 0.1 for k, v in res.items() if not k.startswith("|lambda|"))
    eig_ok = all(
        abs(best["eigenvalues"].get(c, math.nan) - PAPER_EIG[c]) <= 0.15 for c in PAPER_EIG
    ) if best["eigenvalues"] else None  # fmt: skip
    double, _single = params_of(best["theta"])
    masses = ("m_body", "m_mover", "m_foot")
    fitted = [k for k in BOUNDS if hasattr(double, k)]
    return {
        "candidates": len([r for r in rows if r.get("ok")]),
        "best_theta": best["theta"],
        "best_params": {k: getattr(double, k) for k in (*masses, *fitted)},
        "best_cost": best["cost"],
        "best_max_abs_residual": best["max_abs_residual"],
        "table_within_10_percent": table_ok,
        "eigenvalues_within_0_15": eig_ok,
        "eigenvalues": best["eigenvalues"],
        "residuals": res,
        "shipped_cost": shipped["cost"] if shipped else None,
        "shipped_max_abs_residual": shipped["max_abs_residual"] if shipped else None,
    }


def sensitivity(rows: list[dict]):
    """``(fitted names, S)``: S[i, j] the change of residual i for the step of fitted quantity j
    in the last Jacobian of the refinement (None without one)."""
    best = _best(rows)
    jac = [r for r in rows if r.get("ok") and str(r.get("stage", "")).startswith("jacobian")]
    if best is None or not jac:
        return None
    last = max(r["stage"] for r in jac)
    js = [r for r in jac if r["stage"] == last]
    first = next(i for i, r in enumerate(rows) if r.get("stage") == last)
    base = _best(rows[:first]) or best  # the point the last Jacobian was taken at
    keys = list(best["theta"])
    fitted = [keys[int(np.argmax(np.abs(np.subtract(r["z"], base["z"]))))] for r in js]
    names = list(best["residuals"])
    S = np.array([[r["residuals"][n] - base["residuals"][n] for r in js] for n in names])
    return fitted, S


def figures(rows: list[dict], out) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = _best(rows)
    if best is None:
        return []
    shipped = rows[0] if rows and rows[0].get("ok") else None
    names = list(best["residuals"])
    fig, axes = plt.subplots(1, 2, figsize=(15, 0.22 * len(names) + 1.5))
    y = np.arange(len(names))
    ax = axes[0]
    if shipped is not None:
        ax.barh(y + 0.2, [shipped["residuals"][n] for n in names], 0.4, label="shipped set")
    ax.barh(y - 0.2, [best["residuals"][n] for n in names], 0.4, label="best candidate")
    for x in (-0.1, 0.1):
        ax.axvline(x, color="k", lw=0.8, ls="--")
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("residual: (ours - paper) / paper; eigenvalues (ours - paper) / 1.5")
    ax.legend(fontsize=8)
    ax.set_title("residual map (within 10 % or 0.15: inside the dashed lines)")
    # sensitivity: how far each fitted quantity moves each residual (the last Jacobian)
    sens = sensitivity(rows)
    ax = axes[1]
    if sens is not None:
        fitted, S = sens
        # on the scale of the tolerance (0.1): what a small step can buy; larger ones saturate
        im = ax.imshow(S, aspect="auto", cmap="coolwarm", vmin=-0.1, vmax=0.1)
        ax.set_xticks(range(len(fitted)), fitted, rotation=90, fontsize=7)
        ax.set_yticks(y, names, fontsize=7)
        ax.set_title("change of each residual for a step of 3 % of each fitted range")
        fig.colorbar(im, ax=ax, extend="both")
    else:
        ax.axis("off")
    fig.tight_layout()
    name = "calibration_residuals.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return [name]


def report(rows: list[dict], out, figs: list[str]) -> str:
    from .reproduce import PAPER_EIG, PAPER_TABLE

    a = answer(rows)
    if not a:
        return "# Calibration to the paper\n\nNo candidate could be evaluated.\n"
    best = _best(rows)
    lines = [
        "# Calibration to the paper's Table I and eigenvalues",
        "",
        f"{a['candidates']} candidates (the shipped set, a global Sobol sample, then "
        "Levenberg-Marquardt steps). Largest residual: best "
        f"{a['best_max_abs_residual']:.3f}, shipped {a['shipped_max_abs_residual']:.3f} "
        f"(cost {a['best_cost']:.3f} against {a['shipped_cost']:.3f}). Table I within 10 %: "
        f"{'yes' if a['table_within_10_percent'] else 'no'}; eigenvalues within 0.15: "
        f"{ {True: 'yes', False: 'no', None: 'not computed'}[a['eigenvalues_within_0_15']] }.",
        "",
        *[f"![{f}]({f})" for f in figs],
        "",
        "| fitted | best | shipped | bounds |",
        "|---|---|---|---|",
    ]
    from hopper_description.parameters import default_params

    shipped = theta_of_params(default_params("double"))
    for n, v in best["theta"].items():
        lo, hi, unit = BOUNDS[n]
        lines.append(f"| {n} [{unit}] | {v:.4g} | {shipped[n]:.4g} | {lo:g}-{hi:g} |")
    lines += ["", "| robot, H_f | F_max ours / paper [N] | η_mech | η_elec |", "|---|---|---|---|"]
    for key, ours in best["table"].items():
        name, h = key.split("_")
        p = PAPER_TABLE[name][float(h)]
        lines.append(
            f"| {name} {h} m | {ours[0]:.1f} / {p[0]:.1f} | {ours[1]:.2f} / {p[1]:.2f} | "
            f"{ours[2]:.2f} / {p[2]:.2f} |"
        )
    if best["eigenvalues"]:
        lines += ["", "| case | max abs(λ) ours | paper |", "|---|---|---|"]
        for c, v in best["eigenvalues"].items():
            lines.append(f"| {c} | {v:.3f} | {PAPER_EIG[c]} |")
    sens = sensitivity(rows)
    if sens is not None:
        fitted, S = sens
        names = list(best["residuals"])
        out_of = [(i, n) for i, n in enumerate(names) if abs(best["residuals"][n]) > 0.1]
        if out_of:
            lines += ["", "Residuals beyond 0.1 at the best candidate, and the most that a step "
                      "of 3 % of its range of any one fitted quantity moves each. Where that is "
                      "small against the residual, closing it takes a large change of that "
                      "quantity, which the other residuals pay for: the least-squares balance, "
                      "not a bound, stops the fit there.", ""]  # fmt: skip
            for i, n in out_of:
                j = int(np.argmax(np.abs(S[i])))
                lines.append(
                    f"- {n}: {best['residuals'][n]:+.3f}; largest step effect "
                    f"{S[i, j]:+.3f} ({fitted[j]})"
                )
    worst = sorted(best["residuals"].items(), key=lambda kv: -abs(kv[1]))[:5]
    lines += ["", "Largest residuals of the best candidate: "
              + ", ".join(f"{k} {v:+.3f}" for k, v in worst) + "."]  # fmt: skip
    return "\n".join(lines) + "\n"
