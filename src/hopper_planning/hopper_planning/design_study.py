"""The design sweep: stiffness ratio k_p/k_s x foot clearance, every hybrid cycle of the robot.

Per grid point: the parallel spring k_p = ratio * k_s of the shipped double-spring set (ratio 0
is the single-spring robot: no second spring and no damping of it, the paper's Sec. III), every
cycle of that model optimized (min int u^2 dt), and of the cheapest: its cost, peak force,
mechanical and electrical efficiency (the paper's definitions) and the largest eigenvalue
modulus of the open-loop return map of the 1 kHz loop the nodes run (< 1: the open-loop
playback is stable). The report answers where the best cycle lies in k_p/k_s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

VERSION = "1"  # bump when a task's result would change: the cache keys include it
DEFAULT_GRID = {
    "ratio": [0.0, 0.25, 0.5, 0.75, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0],
    "clearance": [0.1, 0.2, 0.3, 0.4, 0.5],
}
FIELDS = ("cost_N2s", "F_max_N", "eta_mech", "eta_elec", "max_abs_lambda")


def params_of(ratio: float):
    from hopper_description.parameters import default_params

    if not 0.0 <= ratio <= 10.0:
        raise ValueError(f"ratio {ratio!r} outside [0, 10]")
    if ratio == 0.0:
        return default_params("single")
    base = default_params("double")
    return base.replace(k_p=ratio * base.k_s)


def run_point(task: dict) -> dict:
    """One grid point (``ratio``, ``clearance`` [m]); raises if no cycle can be solved."""
    from hopper_description.model import HopperModel

    from . import analysis, closed_loop
    from .optimizer import CYCLES, OptimizationError, solve_hop

    ratio, clearance = float(task["ratio"]), float(task["clearance"])
    model = HopperModel(params_of(ratio))
    costs, best = {}, None
    for cycle, (model_name, _phases, _desc) in CYCLES.items():
        if model_name != model.params.model:
            continue
        try:
            hop = solve_hop(model, clearance, cycle)
        except OptimizationError:
            costs[cycle] = None
            continue
        costs[cycle] = hop.cost
        if best is None or hop.cost < best.cost:
            best = hop
    if best is None:
        raise RuntimeError(f"no cycle converged at k_p/k_s {ratio}, {clearance} m: {costs}")
    e = analysis.efficiency(model, best)
    rm = closed_loop.loop_return_map(model, closed_loop.trajectory_of(best, model))
    return {
        "cycle": best.cycle,
        "cost_N2s": best.cost,
        "F_max_N": e["F_max_N"],
        "eta_mech": e["eta_mech"],
        "eta_elec": e["eta_elec"],
        "max_abs_lambda": rm.max_modulus,
        "cycle_costs": costs,
    }


def answer(rows: list[dict]) -> dict:
    """Per clearance, the ratio of least cost and of best electrical efficiency."""
    out = {}
    ok = [r for r in rows if r.get("ok")]
    for h in sorted({r["clearance"] for r in ok}):
        at = [r for r in ok if r["clearance"] == h]
        cheapest = min(at, key=lambda r: r["cost_N2s"])
        best_elec = max(at, key=lambda r: r["eta_elec"])
        out[f"{h:.2f}"] = {
            "least_cost_ratio": cheapest["ratio"],
            "least_cost_N2s": cheapest["cost_N2s"],
            "best_eta_elec_ratio": best_elec["ratio"],
            "best_eta_elec": best_elec["eta_elec"],
            "stable_ratios": sorted(r["ratio"] for r in at if r["max_abs_lambda"] < 1.0),
        }
    return out


def figures(rows: list[dict], out: Path) -> list[str]:
    """Heat maps over (k_p/k_s, clearance) of the five figures; failed points blank."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ratios = sorted({r["ratio"] for r in rows})
    heights = sorted({r["clearance"] for r in rows})
    titles = {
        "cost_N2s": "min cost [N² s]",
        "F_max_N": "F_max [N]",
        "eta_mech": "η_mech",
        "eta_elec": "η_elec",
        "max_abs_lambda": "open-loop max |λ|",
    }
    fig, axes = plt.subplots(1, len(FIELDS), figsize=(4.2 * len(FIELDS), 3.6))
    for ax, f in zip(axes, FIELDS, strict=True):
        grid = np.full((len(heights), len(ratios)), np.nan)
        for r in rows:
            if r.get("ok"):
                grid[heights.index(r["clearance"]), ratios.index(r["ratio"])] = r[f]
        # Cost and peak force span an order of magnitude (the single-spring column): log.
        norm = "log" if f in ("cost_N2s", "F_max_N") and np.nanmin(grid) > 0 else None
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", norm=norm)
        ax.set_xticks(range(len(ratios)), [f"{v:g}" for v in ratios], rotation=90)
        ax.set_yticks(range(len(heights)), [f"{v:g}" for v in heights])
        ax.set_xlabel("k_p / k_s")
        ax.set_ylabel("foot clearance [m]")
        ax.set_title(titles[f])
        if f == "cost_N2s":  # the least cost per clearance
            for i, row in enumerate(grid):
                if np.isfinite(row).any():
                    ax.plot(int(np.nanargmin(row)), i, "w*", ms=10)
        if f == "max_abs_lambda":
            ax.contour(grid, levels=[1.0], colors="w", linewidths=1.5)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    name = "design_heatmaps.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return [name]


def report(rows: list[dict], out: Path, figs: list[str]) -> str:
    a = answer(rows)
    failed = [r for r in rows if not r.get("ok")]
    lines = [
        "# Design sweep: stiffness ratio and foot clearance",
        "",
        f"{len(rows)} points, {len(failed)} failed. Each point: every hybrid cycle of the robot "
        "optimized (min ∫u² dt), the cheapest kept; efficiencies as the paper defines them; "
        "max |λ| of the open-loop return map of the 1 kHz loop the nodes run.",
        "",
        *[f"![{f}]({f})" for f in figs],
        "",
        "| clearance [m] | least cost at k_p/k_s | cost [N² s] | best η_elec at k_p/k_s | "
        "η_elec | open loop stable at k_p/k_s |",
        "|---|---|---|---|---|---|",
    ]
    for h, v in a.items():
        stable = ", ".join(f"{x:g}" for x in v["stable_ratios"]) or "none"
        lines.append(
            f"| {h} | {v['least_cost_ratio']:g} | {v['least_cost_N2s']:.1f} | "
            f"{v['best_eta_elec_ratio']:g} | {100 * v['best_eta_elec']:.1f} % | {stable} |"
        )
    if a:
        least = [v["least_cost_ratio"] for v in a.values()]
        lines += [
            "",
            f"The least cost lies at k_p/k_s = {min(least):g}-{max(least):g} over the clearances "
            '(the paper: best with the two stiffnesses "close together").',
        ]
    if failed:
        lines += ["", "Failed points:", ""]
        lines += [f"- k_p/k_s {r['ratio']:g}, {r['clearance']:g} m: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"
