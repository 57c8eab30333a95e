"""``reproduce``: the paper's simulation results from one command.

Solves the optimal hop of both models at foot clearances 0.1-0.5 m, checks each against the
simulator, computes peak force and mechanical/electrical efficiency (Table I), compares the
candidate hybrid cycles at 0.3 m, runs the 1 kHz loop the nodes run (steady apex, the
efficiency of what the robot does, hold included), computes the apex return-map eigenvalues of
that loop (single open loop, single with PD on y, double open loop), and writes ``report.md``,
``results.json``, PNG figures (the paper's Fig. 4a-d) and the trajectory files into ``--out``.

    reproduce --out results/
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

from hopper_control.controller import ControllerConfig
from hopper_control.trajectory_file import load_trajectory, save_trajectory
from hopper_description.bounded_io import MAX_SIDE_FILE, read_text_bounded
from hopper_description.model import HopperModel
from hopper_description.parameters import (
    ParameterError,
    default_params,
    load_params,
    params_from_dict,
)

from . import analysis, closed_loop
from .optimizer import CYCLES, PAPER_CYCLE, OptimizationError, guess_from, solve_best, solve_hop
from .study_runner import run_tasks, source_digest

CLEARANCES = (0.1, 0.2, 0.3, 0.4, 0.5)
PAPER_TABLE = {  # H_f: (F_max, eta_mech, eta_elec) single, then double (paper Table I)
    "single": {
        0.1: (95.2, 0.25, 0.17),
        0.2: (183.4, 0.26, 0.16),
        0.3: (250.1, 0.29, 0.16),
        0.4: (303.0, 0.30, 0.15),
        0.5: (348.1, 0.30, 0.15),
    },
    "double": {
        0.1: (50.9, 0.78, 0.58),
        0.2: (98.3, 0.77, 0.55),
        0.3: (132.6, 0.76, 0.54),
        0.4: (165.2, 0.76, 0.52),
        0.5: (196.4, 0.76, 0.51),
    },
}
PAPER_EIG = {"single_open": 1.711, "single_pd": 0.332, "double_open": 0.803}
PD_GAINS = {"kp": 1000.0, "kd": 60.0}  # N/m, N s/m: PD on y for the single-spring robot
REGULATED = ControllerConfig(apex_regulation=True)  # the apex regulator, its default gains
EXTRA_CASES = ("double_regulated",)  # loops beyond the paper's, at 0.3 m only


CASES = {  # return map case -> (model, the closed loop's options)
    "single_open": ("single", {}),
    "single_pd": ("single", PD_GAINS),
    "double_open": ("double", {}),
    "double_regulated": ("double", {"controller": REGULATED}),
}
FIGURES = (
    "fig4a_body_height.png",
    "fig4b_forces_all_clearances.png",
    "fig4c_deflections.png",
    "fig4d_force_comparison.png",
)
RETURN_MAP_FIELDS = (
    "fixed_point",
    "section",
    "eigenvalues_real",
    "eigenvalues_imag",
    "max_modulus",
    "fit_size",
    "fit_misfit",
    "multi_hop",
    "paper_max_modulus",
    "gains",
    "apex_regulation",
)


def log(msg: str) -> None:
    print(msg, flush=True)


def solve_series(model: HopperModel, clearances=CLEARANCES):
    """Solve every clearance, each from the deterministic guess and from its neighbour's
    solution (continuation), keeping the cheapest."""
    hops, prev = {}, None
    for h in clearances:
        guesses = (guess_from(prev),) if prev is not None else ()
        hop = solve_best(model, h, guesses=guesses)
        hops[h] = prev = hop
        log(f"  solved {hop.summary()}")
    return hops


def run(
    out: Path,
    models: dict[str, HopperModel],
    clearances=CLEARANCES,
    cycles=True,
    eigen_clearances=CLEARANCES,
    workers: int = 2,
):
    """The reproduction into ``out``. Its content key (the code's source digest and every
    input) is kept in results.json: a run with the same key finds it and reuses the whole
    result; otherwise each return map is a task on a local Dask cluster of ``workers``
    processes, cached by content in ``out/tasks`` (a changed input reruns only what it
    touches)."""
    t_all = time.perf_counter()
    version = source_digest()
    key = content_key(version, models, clearances, cycles, eigen_clearances)
    reused = reusable(out, key, models, clearances)
    if reused is not None:
        log(f"reproduce: code and inputs unchanged since {out / 'results.json'}: reused")
        return reused
    out.mkdir(parents=True, exist_ok=True)
    (out / "trajectories").mkdir(exist_ok=True)
    results: dict = {"clearances": list(clearances), "models": {}, "paper": {}}
    hops: dict[str, dict[float, object]] = {}
    t_solve = time.perf_counter()
    for name, model in models.items():
        log(f"[1/4] optimizing the {name}-spring robot ({PAPER_CYCLE[name]})")
        hops[name] = solve_series(model, clearances)
    solve_wall = time.perf_counter() - t_solve
    trajectories = _validate(out, models, hops, results)
    if cycles:
        _cycles(models, results)
    eig = _return_maps(out, models, trajectories, eigen_clearances, version, workers)
    results["eigenvalues"] = eig
    results["timing"] = {"solve_all_s": solve_wall, "total_s": time.perf_counter() - t_all}
    results["content_key"] = key
    figures(out, models, hops)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
    (out / "report.md").write_text(report_md(results))
    log(
        f"wrote {out}/report.md, results.json, fig4a-d PNGs, trajectories/ "
        f"({results['timing']['total_s']:.1f} s)"
    )
    return results


def _validate(out: Path, models, hops, results: dict) -> dict:
    """[2/4] Each optimal hop against the simulator, its efficiency and what the 1 kHz loop
    of the nodes makes of it; the trajectory files. Returns them by model and clearance."""
    log("[2/4] validating against the simulator, efficiency, the 1 kHz loop of the nodes")
    trajectories: dict[str, dict] = {}
    for name, model in models.items():
        rows = {}
        for h, hop in hops[name].items():
            v = analysis.validate(model, hop)
            e = analysis.efficiency(model, hop)
            path = out / "trajectories" / f"{name}_{h:.2f}.npz"
            save_trajectory(path, hop, model)
            tf = trajectories.setdefault(name, {})[h] = load_trajectory(path, model.params)
            gains = PD_GAINS if name == "single" else {}
            loss = e["E_loss_passive_J"]
            robot = closed_loop.robot_efficiency(model, tf, loss, **gains)
            constant = closed_loop.robot_efficiency(
                model, closed_loop.with_constant_hold(tf), loss, **gains
            )
            steady = closed_loop.steady_apex(model, tf, **gains)
            rows[f"{h:.1f}"] = {
                **e,
                "robot": robot,
                "robot_constant_hold": constant,
                "loop": "PD on y" if gains else "open loop",
                "loop_apex_clearance_m": steady["apex_clearance_m"],
                "loop_steady_apex_m": steady["steady_m"],
                "cost_N2s": hop.cost,
                "durations_s": hop.durations,
                "hold_force_N": hop.hold_force(model),
                "solver": hop.solver,
                "validation": {k: v[k] for k in v if k != "events"},
                "simulated_events": v["events"],
            }
            log(
                f"  {name} {h:.1f} m: F_max {e['F_max_N']:6.1f} N, eta_mech "
                f"{100 * e['eta_mech']:4.1f} %, eta_elec {100 * e['eta_elec']:4.1f} %, "
                f"playback apex error {1e3 * v['apex_position_error_m']:.3f} mm; the 1 kHz "
                f"loop: eta_elec {100 * robot['eta_elec']:4.1f} % (constant hold "
                f"{100 * constant['eta_elec']:4.1f} %), steady apex {steady['steady_m']:.4f} m"
            )
        results["models"][name] = {"parameter_hash": model.params.hash, "table": rows}
    results["paper"]["table"] = {
        m: {f"{h:.1f}": v for h, v in t.items()} for m, t in PAPER_TABLE.items()
    }
    return trajectories


def _cycles(models, results: dict) -> None:
    """[3/4] Every hybrid cycle at 0.3 m; the cheapest per robot."""
    log("[3/4] comparing hybrid cycles at 0.3 m")
    results["cycles"] = {}
    for cyc, (mname, _phases, desc) in CYCLES.items():
        if mname not in models:
            continue
        try:
            hop = solve_hop(models[mname], 0.3, cyc)
            results["cycles"][cyc] = {
                "model": mname,
                "description": desc,
                "cost_N2s": hop.cost,
                "F_max_N": hop.f_max,
                "converged": True,
            }
        except OptimizationError as err:
            results["cycles"][cyc] = {
                "model": mname,
                "description": desc,
                "converged": False,
                "report": err.report,
            }
        log(f"  {cyc}: {results['cycles'][cyc].get('cost_N2s', 'failed')}")
    for mname in models:
        ok = {c: r for c, r in results["cycles"].items() if r["model"] == mname and r["converged"]}
        results.setdefault("cheapest_cycle", {})[mname] = min(ok, key=lambda c: ok[c]["cost_N2s"])


def _return_maps(out: Path, models, trajectories, eigen_clearances, version, workers) -> dict:
    """[4/4] The apex return maps of the 1 kHz loop, tasks on a local Dask cluster cached by
    content."""
    log("[4/4] apex return maps of the 1 kHz loop the nodes run")
    tasks = [
        {
            "case": case,
            "model": mname,
            "clearance": h,
            "params": models[mname].params.as_dict(),
            "trajectory": str(out / "trajectories" / f"{mname}_{h:.2f}.npz"),
        }
        for case, (mname, _loop) in CASES.items()
        if mname in models
        for h in eigen_clearances
        if h in trajectories.get(mname, {}) and (case not in EXTRA_CASES or h == 0.3)
    ]
    rows = run_tasks(
        "reproduce",
        version,
        tasks,
        return_map,
        out,
        workers=workers,
        log=log,
        label=lambda t: f"{t['case']} {t['clearance']:.1f} m",
    )
    eig: dict = {}
    for row in rows:
        if not row["ok"]:
            raise RuntimeError(f"return map {row['case']} {row['clearance']} m: {row['error']}")
        case, h = row["case"], row["clearance"]
        entry = eig.setdefault(case, {})[f"{h:.1f}"] = {k: row[k] for k in RETURN_MAP_FIELDS}
        check = entry["multi_hop"]
        log(
            f"  {case} {h:.1f} m: max |lambda| = {entry['max_modulus']:.3f} at the loop's fixed "
            f"point ({entry['fixed_point']['max_modulus_at_optimum']:.3f} at the optimum), "
            f"multi-hop {check['first_hop_ratio']:.3f} (first hop), {check['growth']:.3f} "
            f"(growth over {check['hops_used']}: {verdict(check)})"
            + (f" (paper {PAPER_EIG[case]})" if h == 0.3 and case in PAPER_EIG else "")
        )
    return eig


def return_map(task: dict) -> dict:
    """One apex return map of the 1 kHz loop (a task: plain values in and out), linearized at
    the sampled loop's own fixed point, found by shooting from the optimal apex with the map
    there (the loop leaves that apex by a fraction of a mm); checked over several hops."""
    params = params_from_dict(task["params"], "reproduce task")
    model, h = HopperModel(params), task["clearance"]
    tf = load_trajectory(task["trajectory"], params)
    loop = CASES[task["case"]][1]
    at_optimum = closed_loop.loop_return_map(model, tf, **loop)
    start, residual = closed_loop.loop_fixed_point(model, tf, at_optimum, **loop)
    rm = closed_loop.loop_return_map(model, tf, **loop, start=start)
    check = closed_loop.error_ratios(model, tf, rm, **loop)
    entry = {
        "fixed_point": {
            "offset": dict(zip(rm.names, start.tolist(), strict=True)),
            "residual_steps": residual,
            "optimum_residual_steps": at_optimum.start_residual,
            "max_modulus_at_optimum": at_optimum.max_modulus,
        },
        "section": list(rm.names),
        "eigenvalues_real": rm.eigenvalues.real.tolist(),
        "eigenvalues_imag": rm.eigenvalues.imag.tolist(),
        "max_modulus": rm.max_modulus,
        "fit_size": rm.size,
        "fit_misfit": rm.misfit,
        "multi_hop": check,
        "paper_max_modulus": PAPER_EIG.get(task["case"]) if h == 0.3 else None,
        "gains": {k: v for k, v in loop.items() if k != "controller"},
        "apex_regulation": "controller" in loop,
    }
    return json.loads(json.dumps(entry, default=_plain))  # numpy scalars to plain numbers


def _plain(v):
    return v.tolist() if hasattr(v, "tolist") else float(v)


def content_key(version: str, models, clearances, cycles, eigen_clearances) -> str:
    """The run's content key: the code's source digest and every input."""
    blob = {
        "version": version,
        "params": {name: m.params.as_dict() for name, m in models.items()},
        "clearances": list(clearances),
        "cycles": cycles,
        "eigen_clearances": list(eigen_clearances),
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:20]


def reusable(out: Path, key: str, models, clearances) -> dict | None:
    """The results in ``out`` if they were made with this content key and nothing of the
    run's output is missing (report, figures, every trajectory)."""
    path = out / "results.json"
    try:
        results = json.loads(read_text_bounded(path, MAX_SIDE_FILE, "results"))
    except (OSError, ValueError):
        return None
    files = [out / "report.md", *(out / f for f in FIGURES)]
    files += [out / "trajectories" / f"{m}_{h:.2f}.npz" for m in models for h in clearances]
    if results.get("content_key") != key or not all(f.exists() for f in files):
        return None
    return results


def verdict(check: dict) -> str:
    """The multi-hop check in words."""
    if not check["checked"]:
        return "fewer than 3 hops in the linear range: not checked"
    return "agrees within 5 %" if check["agrees"] else "differs by more than 5 %"


def figures(out: Path, models, hops):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if "double" in hops and 0.3 in hops["double"]:
        m, hop = models["double"], hops["double"][0.3]
        t, x, u, _d = hop.dense(m)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, x[:, 0], label="$z_b$")
        ax.axhline(m.params.l_leg, ls="--", color="gray", label="ground contact threshold")
        _finish(
            fig,
            ax,
            out / FIGURES[0],
            xlabel="time from apex [s]",
            ylabel="body height [m]",
            title="Fig. 4a: optimal body height, double spring, 0.3 m",
        )
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, 1e3 * x[:, 1], label="$y$ (parallel)")
        ax.plot(t, 1e3 * x[:, 2], label=r"$\delta$ (series)")
        _finish(
            fig,
            ax,
            out / FIGURES[2],
            xlabel="time from apex [s]",
            ylabel="deflection [mm]",
            title="Fig. 4c: spring deflections, double spring, 0.3 m",
        )
    if "double" in hops:
        m = models["double"]
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for h, hop in hops["double"].items():
            k = hop.touchdown_phase
            p = hop.phases[k]
            ax.plot(1e3 * p.t, p.u, label=f"{h:.1f} m")
        _finish(
            fig,
            ax,
            out / FIGURES[1],
            xlabel="time in D3 [ms]",
            ylabel="force [N]",
            title="Fig. 4b: optimal force in D3 for five clearances (double)",
        )
    if all(n in hops and 0.3 in hops[n] for n in ("double", "single")):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for n in ("single", "double"):
            tau, u, *_ = hops[n][0.3].playback_profile(models[n])
            sel = tau < 0.12
            ax.plot(1e3 * tau[sel], u[sel], label=f"{n} spring")
        _finish(
            fig,
            ax,
            out / FIGURES[3],
            xlabel="time since touchdown [ms]",
            ylabel="force [N]",
            title="Fig. 4d: optimal force, single vs double, 0.3 m",
        )


def _finish(fig, ax, path: Path, **labels):
    """Label, legend, lay out, save and close one report figure."""
    import matplotlib.pyplot as plt

    ax.set(**labels)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_md(r: dict) -> str:
    """The report of a reproduction's results: Table I, what the robot does, the return
    maps, the cycles, the figures."""
    lines = _table_one(r) + _what_the_robot_does(r) + _return_maps_md(r)
    lines += _cycles_md(r) + _figures_md(r)
    return "\n".join(lines) + "\n"


def _table_one(r: dict) -> list[str]:
    """Table I against the paper."""
    lines = ["# Reproduction of Ambrose & Ames, Table I and the return-map eigenvalues", ""]
    lines += ["Numbers computed by `reproduce` (hopper_control); paper values beside them.", ""]
    lines += ["## Table I: peak force and efficiency", ""]
    lines += [
        "| H_f [m] | model | F_max [N] | paper | eta_mech | paper | eta_elec | paper | "
        "playback apex error [mm] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for h in r["clearances"]:
        for m in ("single", "double"):
            if m not in r["models"]:
                continue
            row = r["models"][m]["table"][f"{h:.1f}"]
            pf, pm, pe = r["paper"]["table"][m][f"{h:.1f}"]
            lines.append(
                f"| {h:.1f} | {m} | {row['F_max_N']:.1f} | {pf} | {100 * row['eta_mech']:.0f} % |"
                f" {100 * pm:.0f} % | {100 * row['eta_elec']:.0f} % | {100 * pe:.0f} % | "
                f"{1e3 * row['validation']['apex_position_error_m']:.3f} |"
            )
    if all(m in r["models"] for m in ("single", "double")):
        lines += [
            "",
            "Peak-force reduction double vs single: "
            + ", ".join(
                f"{h:.1f} m: {
                    100
                    * (
                        1
                        - r['models']['double']['table'][f'{h:.1f}']['F_max_N']
                        / r['models']['single']['table'][f'{h:.1f}']['F_max_N']
                    ):.0f} %"
                for h in r["clearances"]
            )
            + " (paper: about 40-47 %).",
        ]
    return lines


def _what_the_robot_does(r: dict) -> list[str]:
    """The 1 kHz loop's efficiency beside the paper's definition."""
    lines: list[str] = []
    lines += [
        "",
        "## What the robot does: the 1 kHz loop of the nodes",
        "",
        "The paper's efficiencies count the optimal force only. The robot also pulls the mover",
        "onto its stop through the locked flights (a one-sided stop cannot hold it against the",
        "foot's vibration after lift-off) and plays the force through a 1 kHz zero-order hold.",
        "`eta_elec robot` is the passive loss over sum |I V| dt of one hop of that loop (the",
        "single-spring robot with PD on y, the double open loop), with the least pull that keeps",
        "the mover locked; `constant hold` with the worst pull held throughout the flight.",
        "",
        "| H_f [m] | model | eta_elec (paper's definition) | eta_elec robot | flight part "
        "[J] | constant hold | eta_mech robot | loop steady apex [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for h in r["clearances"]:
        for m in ("single", "double"):
            row = r["models"].get(m, {}).get("table", {}).get(f"{h:.1f}")
            if row is None:
                continue
            rb, ch = row["robot"], row["robot_constant_hold"]
            lines.append(
                f"| {h:.1f} | {m} | {100 * row['eta_elec']:.0f} % | {100 * rb['eta_elec']:.0f} % "
                f"| {rb['E_elec_flight_J']:.2f} | {100 * ch['eta_elec']:.0f} % "
                f"({ch['E_elec_flight_J']:.2f} J) | {100 * rb['eta_mech']:.0f} % | "
                f"{row['loop_steady_apex_m']:.4f} ({row['loop']}) |"
            )
    return lines


def _return_maps_md(r: dict) -> list[str]:
    """The return-map eigenvalues of the loop the nodes run."""
    lines: list[str] = []
    if r.get("eigenvalues"):
        lines += [
            "",
            "## Return-map eigenvalues of the loop the nodes run (apex section)",
            "",
            "The map is that of the 1 kHz loop: the estimator's detected touchdown resets the",
            "playback time, the flight pull, the zero-order hold. Its state is the apex section",
            "and the time since the detected touchdown at the apex (with force in flight, the",
            "single-spring hop's next flight depends on it). The map is linearized at the sampled",
            "loop's own fixed point, found by shooting on the map from the optimal apex (the zero-",
            "order hold and the detected touchdown move it off the optimizer's apex; `at opt.` is",
            "the value there). `multi-hop` is the direct check: the loop kicked from the fixed",
            "point along the dominant eigenvector one way and the other, the ratio of the mode's",
            "successive values at the first hop, and its growth per hop over the first n hops that",
            "stay in the linear range (between 0.2 and 20 times the kick); it checks the",
            "eigenvalue when n >= 3, and agrees when within 5 %.",
            "",
            "| case | H_f [m] | max abs(lambda) | at opt. | multi-hop: first | growth (n) | "
            "check | paper | eigenvalues | fit kicks |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for case, per in r["eigenvalues"].items():
            for h, e in per.items():
                ev = ", ".join(
                    f"{a:.3f}{b:+.3f}j" if abs(b) > 1e-9 else f"{a:.3f}"
                    for a, b in zip(e["eigenvalues_real"], e["eigenvalues_imag"], strict=True)
                    if abs(complex(a, b)) > 0.01
                )
                paper = e["paper_max_modulus"] if e["paper_max_modulus"] is not None else ""
                mh, fp = e["multi_hop"], e["fixed_point"]
                check = ("agrees" if mh["agrees"] else "differs") if mh["checked"] else "-"
                lines.append(
                    f"| {case} | {h} | {e['max_modulus']:.3f} | "
                    f"{fp['max_modulus_at_optimum']:.3f} | {mh['first_hop_ratio']:.3f} | "
                    f"{mh['growth']:.3f} ({mh['hops_used']}) | {check} | {paper} | {ev} | "
                    f"x{e['fit_size']:g} (misfit {100 * e['fit_misfit']:.0f} %) |"
                )
        lines += [
            "",
            f"PD on y for the single-spring robot: kp = {PD_GAINS['kp']:g} N/m, "
            f"kd = {PD_GAINS['kd']:g} N s/m, tracking the optimal y(t). `double_regulated` (not",
            "in the paper): the apex regulator on the double spring's open loop (each stance's",
            f"force scaled at the apex, gains {REGULATED.apex_gain:g} / "
            f"{REGULATED.apex_integral_gain:g}); its integral is a coordinate of the map.",
            "",
            "Against the paper (1.711 / 0.332 / 0.803 at 0.3 m): the ordering and the verdicts",
            "agree (the single-spring open loop is unstable, PD on y makes it stable, the double",
            "spring is stable open loop). The single-spring open-loop value is larger here: its",
            "optimum pulls the mover up hard in the last milliseconds before touchdown, so a",
            "touchdown earlier or later than the playback's clock meets a different force; how",
            "strongly depends on the parameter set (the paper publishes none) and on that force.",
            "One eigenvalue near 1 is the mover's position in flight: without the parallel",
            "spring nothing restores it. The sampled loop is rough on the scale of a tenth of a",
            "millimetre (where the touchdown falls in the period), which limits the agreement of",
            "fit and multi-hop check to a few hundredths.",
        ]
    return lines


def _cycles_md(r: dict) -> list[str]:
    """The hybrid cycles at 0.3 m."""
    lines: list[str] = []
    if r.get("cycles"):
        lines += [
            "",
            "## Hybrid cycles at 0.3 m",
            "",
            "| cycle | model | cost [N^2 s] | F_max [N] | description |",
            "|---|---|---|---|---|",
        ]
        for c, v in r["cycles"].items():
            cost = f"{v['cost_N2s']:.1f}" if v["converged"] else "did not converge"
            fm = f"{v['F_max_N']:.1f}" if v["converged"] else "-"
            lines.append(f"| {c} | {v['model']} | {cost} | {fm} | {v['description']} |")
        lines += ["", "Cheapest: " + ", ".join(f"{m}: {c}" for m, c in r["cheapest_cycle"].items())]
    return lines


def _figures_md(r: dict) -> list[str]:
    """The figures and the timing."""
    lines: list[str] = []
    lines += [
        "",
        "## Figures",
        "",
        "![Fig. 4a](fig4a_body_height.png)",
        "![Fig. 4b](fig4b_forces_all_clearances.png)",
        "![Fig. 4c](fig4c_deflections.png)",
        "![Fig. 4d](fig4d_force_comparison.png)",
        "",
        f"Ten solves: {r['timing']['solve_all_s']:.1f} s; whole report "
        f"{r['timing']['total_s']:.1f} s.",
    ]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="reproduce", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/reproduce"))
    ap.add_argument("--double-params", type=Path, help="YAML file for the double-spring robot")
    ap.add_argument("--single-params", type=Path, help="YAML file for the single-spring robot")
    ap.add_argument(
        "--eigen-clearances",
        type=float,
        nargs="+",
        default=list(CLEARANCES),
        help="foot clearances [m] of the return maps (default: all five)",
    )
    ap.add_argument(
        "--workers", type=int, default=2, help="worker processes of the return maps (default 2)"
    )
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error(f"--workers {a.workers}: expected at least 1")
    try:
        models = {
            "single": HopperModel(
                load_params(a.single_params) if a.single_params else default_params("single")
            ),
            "double": HopperModel(
                load_params(a.double_params) if a.double_params else default_params("double")
            ),
        }
    except ParameterError as e:
        print(f"reproduce: {e}", file=sys.stderr)
        return 2
    try:
        run(a.out, models, eigen_clearances=tuple(a.eigen_clearances), workers=a.workers)
    except OptimizationError as e:
        print(f"reproduce: {e}\n{json.dumps(e.report, indent=1)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
