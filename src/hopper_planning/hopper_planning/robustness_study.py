"""Robustness Monte Carlo: the 0.3 m hop of both robots, open loop, with PD on y, and with
the apex regulator, under parameter error, sensor noise and actuation delay, 50 hops per
sample.

Each sample is a robot whose parameters differ from the set its trajectory was optimized for:
every damping by a factor uniform in [0.5, 1.5], every stiffness in [0.9, 1.1], every mass in
[0.95, 1.05] (the single-spring robot keeps k_p = c_p = 0); an actuation delay of 0-3 periods
(the controller configured for it, as the nodes are); the sensor noise of the simulator's
default sensors on every sampled coordinate. It runs the sampled 1 kHz loop
(:mod:`hopper_planning.batch_loop`: the controller's law, the touchdown detected at the sample
of the period it falls in) with the trajectory of the nominal set.

Per sample: whether it keeps hopping (50 apexes, none below half the target), the steady apex
error (mean of hops 30-50 minus the target), the apex spread (their standard deviation) and
the apex return map's eigenvalue estimated from the run (the least-squares ratio of successive
apex changes over hops 1-20, |λ|; NaN once the changes sink into the noise).
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np

VERSION = "3"  # 2: the regulated control; 3: one population for every control, the wrong start
TARGET = 0.3  # [m]
HOPS = 50
# The regulated robots once more from an apex this far [m] below the target, for this many hops:
# how many hops until every apex stays within SETTLE [m] of the target.
WRONG_START, WRONG_START_HOPS, SETTLE = -0.05, 20, 2e-3
DEFAULT_GRID = {
    "robot": ["double", "single"],
    "control": ["open", "pd", "regulated"],
    "chunk": list(range(40)),
    "samples": [250],
}
PD = {"kp": 1000.0, "kd": 60.0}  # [N/m, N s/m] on y (the reproduce command's gains)
CONTROLS = ("open", "pd", "regulated")
# The regulator acts on top of each robot's default loop: open loop for the double spring
# (stable by itself), PD on y for the single (unstable without it).
DEFAULT_LOOP = {"double": "open", "single": "pd"}
ERRORS = {  # relative half-widths of the uniform parameter errors
    "c_b": 0.5, "c_p": 0.5, "c_s": 0.5,
    "k_p": 0.1, "k_s": 0.1,
    "m_body": 0.05, "m_mover": 0.05, "m_foot": 0.05,
}  # fmt: skip
FIELDS = ("hopping_fraction", "steady_error_mm_median", "spread_mm_median", "lambda_median")


@functools.lru_cache(maxsize=4)
def nominal(robot: str):
    """The shipped parameter set and its optimal 0.3 m trajectory (solved once per worker)."""
    from hopper_description.model import HopperModel
    from hopper_description.parameters import default_params

    from .closed_loop import trajectory_of
    from .optimizer import solve_best

    model = HopperModel(default_params(robot))
    return model, trajectory_of(solve_best(model, TARGET), model)


def sample_params(base, rng):
    """One robot of the population: each named parameter times 1 + U(-e, e)."""
    changes = {k: getattr(base, k) * (1.0 + rng.uniform(-e, e)) for k, e in ERRORS.items()}
    return base.replace(**changes)


def seed_of(task: dict) -> int:
    """The chunk's robots, the same for every control (the controls compared on one
    population, robot by robot)."""
    blob = f"{task['robot']}/{task['chunk']}".encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:4], "little")


def run_point(task: dict) -> dict:
    """One chunk of samples of one robot and controller."""
    import numba

    from hopper_description.model import HopperModel
    from hopper_sim.sensors import SensorConfig

    from .batch_loop import run_loops

    numba.set_num_threads(1)  # the study's workers are the parallelism
    robot, control, n = task["robot"], task["control"], int(task["samples"])
    if control not in CONTROLS:
        raise ValueError(f"control {control!r}: one of {', '.join(CONTROLS)}")
    model, traj = nominal(robot)
    rng = np.random.default_rng(seed_of(task))
    params = [sample_params(model.params, rng) for _ in range(n)]
    delays = rng.integers(0, 4, n)
    sc = SensorConfig()
    noise = (max(sc.pos_noise), max(sc.vel_noise))
    loop = DEFAULT_LOOP[robot] if control == "regulated" else control
    gains = PD if loop == "pd" else {"kp": 0.0, "kd": 0.0}
    robots = [HopperModel(p) for p in params]
    loop_args = dict(delays=delays, noise=noise, traj_params=model.params, **gains)
    apex, status = run_loops(
        robots, traj, seeds=rng.integers(0, 2**31, n), hops=HOPS,
        regulated=control == "regulated", **loop_args,
    )  # fmt: skip
    per = summarize(apex, status)
    settle = np.full(n, np.nan)
    if control == "regulated" and regulates(model, traj):
        x0 = np.array(traj.apex_state, float)
        x0[0] += WRONG_START  # the whole robot lower at the apex: a lower apex, same motion
        low, low_status = run_loops(
            robots, traj, seeds=rng.integers(0, 2**31, n), hops=WRONG_START_HOPS, x0=x0,
            regulated=True, **loop_args,
        )  # fmt: skip
        settle = settle_hops(low, low_status)
    return {
        "samples": n,
        **aggregate(per),
        "delay": delays.tolist(),
        "hopping": per["hopping"].tolist(),
        "steady_error_m": _nan_list(per["steady_error_m"]),
        "spread_m": _nan_list(per["spread_m"]),
        "lambda": _nan_list(per["lambda"]),
        "settle_hops": _nan_list(settle),
        "errors": {
            k: [getattr(p, k) / getattr(model.params, k) - 1.0 for p in params]
            for k in ERRORS
            if getattr(model.params, k)
        },
    }


def _nan_list(a):
    return [None if not np.isfinite(v) else float(v) for v in a]


def summarize(apex: np.ndarray, status: np.ndarray) -> dict:
    """Per sample: keeps hopping, steady apex error [m], spread [m], |λ| estimate."""
    full = np.isfinite(apex).all(axis=1)
    hopping = (status == 0) & full & (np.nan_to_num(apex, nan=0.0).min(axis=1) >= 0.5 * TARGET)
    tail = apex[:, 29:50]
    with np.errstate(invalid="ignore"):
        steady = np.where(full, tail.mean(axis=1) - TARGET, np.nan)
        spread = np.where(full, tail.std(axis=1), np.nan)
    lam = np.array([eigen_estimate(a) for a in apex])
    return {"hopping": hopping, "steady_error_m": steady, "spread_m": spread, "lambda": lam}


def regulates(model, traj) -> bool:
    """Whether the apex regulator acts on this hop (it leaves a hop without stroke room as it
    is: the single spring's)."""
    from hopper_control.controller import ControllerConfig, PlaybackController
    from hopper_description.actuator import ActuatorLimits

    cc = ControllerConfig(apex_regulation=True)
    return PlaybackController(traj, ActuatorLimits(model.params, thermal=False), cc).regulable


def settle_hops(apex: np.ndarray, status: np.ndarray, tol: float = SETTLE) -> np.ndarray:
    """Per sample: the hops before every later apex stays within ``tol`` [m] of the target
    (0: from the first); NaN if the robot stopped hopping or never settled."""
    out = np.full(len(apex), np.nan)
    for i, (a, st) in enumerate(zip(apex, status, strict=True)):
        if st != 0 or not np.isfinite(a).all():
            continue
        off = np.flatnonzero(np.abs(a - TARGET) > tol)
        n = int(off[-1]) + 1 if len(off) else 0
        if n < len(a):
            out[i] = n
    return out


def eigen_estimate(apex: np.ndarray, hops: int = 20, floor: float = 2e-4) -> float:
    """|λ| of the apex map from a run's transient: the least-squares ratio of successive apex
    changes over the first ``hops`` hops, from changes above ``floor`` [m] (below it the
    sampling roughness and the noise dominate); NaN if fewer than three are left."""
    a = apex[:hops]
    a = a[np.isfinite(a)]
    d = np.diff(a)
    if len(d) < 4:
        return float("nan")
    x, y = d[:-1], d[1:]
    keep = np.abs(x) >= floor
    if keep.sum() < 3:
        return float("nan")
    return float(abs((x[keep] @ y[keep]) / (x[keep] @ x[keep])))


def aggregate(per: dict) -> dict:
    h = per["hopping"]
    ok = h & np.isfinite(per["steady_error_m"])
    lam = per["lambda"][h & np.isfinite(per["lambda"])]
    med = lambda a: float(np.median(a)) if len(a) else float("nan")  # noqa: E731
    return {
        "hopping_fraction": float(h.mean()) if len(h) else float("nan"),
        "steady_error_mm_median": 1e3 * med(per["steady_error_m"][ok]),
        "steady_error_mm_p90": 1e3 * float(np.percentile(np.abs(per["steady_error_m"][ok]), 90))
        if ok.any()
        else float("nan"),
        "spread_mm_median": 1e3 * med(per["spread_m"][ok]),
        "lambda_median": med(lam),
        **_settling(per),
    }


def _settling(per: dict) -> dict:
    """From the wrong start (the regulated rows): the median and p90 of the hops to settle
    and the share of the robots that settled within 10 hops (NaN hops count as not)."""
    s = per.get("settle_hops")
    if s is None or not np.isfinite(s).any():
        return {}
    done = np.where(np.isfinite(s), s, np.inf)
    return {
        "settle_hops_median": float(np.median(done)),
        "settle_hops_p90": float(np.percentile(done, 90)),
        "settled_within_10_fraction": float((done <= 10).mean()),
    }


def _cases(rows: list[dict]) -> dict:
    """Rows pooled per (robot, control): the per-sample lists concatenated."""
    out: dict = {}
    for r in rows:
        if not r.get("ok"):
            continue
        c = out.setdefault((r["robot"], r["control"]), {k: [] for k in _PER})
        for k in _PER:
            c[k] += r.get(k, [None] * len(r["delay"]))
    return out


_PER = ("delay", "hopping", "steady_error_m", "spread_m", "lambda", "settle_hops")


def _arrays(c: dict) -> dict:
    f = lambda v: np.array([np.nan if x is None else x for x in v], float)  # noqa: E731
    return {
        "delay": np.array(c["delay"], int),
        "hopping": np.array(c["hopping"], bool),
        "steady_error_m": f(c["steady_error_m"]),
        "spread_m": f(c["spread_m"]),
        "lambda": f(c["lambda"]),
        "settle_hops": f(c["settle_hops"]),
    }


def answer(rows: list[dict]) -> dict:
    out = {}
    for (robot, control), c in sorted(_cases(rows).items()):
        per = _arrays(c)
        entry = {"samples": len(per["hopping"]), **aggregate(per)}
        entry["hopping_fraction_by_delay"] = {
            str(d): float(per["hopping"][per["delay"] == d].mean())
            for d in range(4)
            if (per["delay"] == d).any()
        }
        out[f"{robot}_{control}"] = entry
    return out


def figures(rows: list[dict], out) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted(_cases(rows).items())
    if not cases:
        return []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    labels = [f"{r} {c}" for (r, c), _ in cases]
    for i, ((_r, _c), c) in enumerate(cases):
        per = _arrays(c)
        frac = [per["hopping"][per["delay"] == d].mean() for d in range(4)]
        axes[0].bar(np.arange(4) + 0.2 * (i - 1.5), frac, width=0.2, label=labels[i])
        err = 1e3 * per["steady_error_m"][per["hopping"]]
        axes[1].hist(err[np.isfinite(err)], bins=40, histtype="step", label=labels[i])
        lam = per["lambda"][per["hopping"] & np.isfinite(per["lambda"])]
        axes[2].hist(lam, bins=np.linspace(0, 2, 41), histtype="step", label=labels[i])
    axes[0].set(xlabel="actuation delay [periods]", ylabel="fraction hopping 50 hops",
                xticks=range(4), ylim=(0, 1.35))  # fmt: skip
    axes[1].set(xlabel="steady apex error [mm] (hopping samples)", ylabel="samples")
    axes[2].set(xlabel="|λ| estimated from the run", ylabel="samples")
    axes[2].axvline(1.0, color="k", lw=0.8)
    axes[0].legend(fontsize=8, loc="upper center", ncol=2)
    for ax in axes[1:]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    name = "robustness.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return [name]


def _settle_cell(v: dict) -> str:
    if "settle_hops_median" not in v:
        return ""
    return (
        f"{v['settle_hops_median']:.0f} ({v['settle_hops_p90']:.0f}), "
        f"{100 * v['settled_within_10_fraction']:.1f} %"
    )


def report(rows: list[dict], out, figs: list[str]) -> str:
    a = answer(rows)
    failed = [r for r in rows if not r.get("ok")]
    total = sum(v["samples"] for v in a.values())
    lines = [
        "# Robustness: parameter error, sensor noise and actuation delay at 0.3 m",
        "",
        f"{total} samples of 50 hops in {len(rows)} tasks ({len(failed)} failed). Each sample: "
        "dampings ×U(0.5, 1.5), stiffnesses ×U(0.9, 1.1), masses ×U(0.95, 1.05), a delay of "
        "0-3 periods (the controller configured for it), the default sensors' noise, the "
        "nominal set's optimal trajectory, the sampled 1 kHz loop.",
        "",
        *[f"![{f}]({f})" for f in figs],
        "",
        "| robot, control | samples | keep hopping | by delay 0/1/2/3 | steady apex error "
        "median (p90 of its size) [mm] | apex spread median [mm] | λ modulus median | "
        f"from {-100 * WRONG_START:.0f} cm low: hops to {1e3 * SETTLE:.0f} mm, median (p90), "
        "within 10 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case, v in a.items():
        by = " / ".join(f"{100 * v['hopping_fraction_by_delay'].get(str(d), np.nan):.0f} %"
                        for d in range(4))  # fmt: skip
        lines.append(
            f"| {case.replace('_', ', ')} | {v['samples']} | {100 * v['hopping_fraction']:.1f} % "
            f"| {by} | {v['steady_error_mm_median']:.2f} ({v['steady_error_mm_p90']:.2f}) | "
            f"{v['spread_mm_median']:.2f} | {v['lambda_median']:.2f} | {_settle_cell(v)} |"
        )
    if failed:
        lines += ["", "Failed tasks:", ""]
        lines += [f"- {r['robot']} {r['control']} chunk {r['chunk']}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"
