"""Benchmark of the exact hybrid integrator (its Python path and its compiled kernel, which the
simulator node and the studies run) against scipy's solve_ivp with event functions, and against
MuJoCo, the peer a user would pick for speed; then the batch mode: N = 1000 robots with
different parameters (each within 10 % of the shipped set) advanced together on every core.

One 0.3 m hop of the default double-spring robot with 1 kHz zero-order-hold input (a 200 N,
50 ms half-sine after touchdown, sampled per period), from apex to the next apex. All solvers
are measured in the same run, taking turns, each timed call after an untimed one of the same
solver (warm caches, as in a running node; the kernel's cold-cache time is reported too); the
reference runs DOP853 at rtol 1e-10, atol 1e-12 with one
solve_ivp call per control period and domain. MuJoCo gets the equivalent model: the three
bodies on slide joints of the same coordinates (z_b, y down, delta), the springs and dampers
as joint stiffness and damping, the hardstops as joint limits, the foot on the ground as a
spring-damper contact (MuJoCo's soft constraints, time constant twice the step, the stiffest it
advises), stepped at 1e-4 and 1e-5 s; its error is its final position against the exact one.
Prints a table, then one JSON line.

    python bench/bench_simulator.py [--repeats 7] [--batch 1000]
"""

import argparse
import json
import os
import statistics
import time

# BLAS worker threads spin for a while after the tables' matrix exponentials and would take a
# core from the batch's threads: one BLAS thread for this benchmark.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_sim.fast import FastSimulator, run_stacked, stacked_tables
from hopper_sim.hybrid import HybridSimulator, ZeroOrderHold, apex_state
from hopper_sim.reference import reference_simulate

PERIOD = 1e-3
T_TOUCHDOWN = 0.2527  # first touchdown from a 0.3 m apex (s), to place the pulse


def hop_forces(duration):
    t = np.arange(0.0, duration, PERIOD)
    tau = t - T_TOUCHDOWN
    return np.where((tau >= 0) & (tau < 0.05), 200.0 * np.sin(np.pi * tau / 0.05), 0.0)


def mujoco_model(p, dt: float):
    """The hop in MJCF: the same generalized coordinates, masses, springs, dampers and limits."""
    import mujoco

    soft = 2 * dt  # [s] contact and limit time constant (solref), critically damped
    sole = 0.01  # [m] height of the foot's box; its bottom face is the sole
    xml = f"""<mujoco model="hopper">
  <option timestep="{dt}" gravity="0 0 -{p.g}" integrator="implicitfast"/>
  <worldbody>
    <geom name="ground" type="plane" size="1 1 0.1" solref="{soft} 1"/>
    <body name="body">
      <joint name="z_b" type="slide" axis="0 0 1" damping="{p.c_b}"/>
      <inertial pos="0 0 0" mass="{p.m_body}" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="mover" pos="0 0 {-p.l_mover}">
        <joint name="y" type="slide" axis="0 0 -1" stiffness="{p.k_p}" damping="{p.c_p}"
               limited="true" range="0 {p.y_stroke}" solreflimit="{soft} 1"/>
        <inertial pos="0 0 0" mass="{p.m_mover}" diaginertia="1e-4 1e-4 1e-4"/>
      </body>
      <body name="foot" pos="0 0 {-p.l_leg}">
        <joint name="delta" type="slide" axis="0 0 1" stiffness="{p.k_s}" damping="{p.c_s}"
               limited="true" range="{p.delta_min} {p.delta_max}" solreflimit="{soft} 1"/>
        <inertial pos="0 0 0" mass="{p.m_foot}" diaginertia="1e-5 1e-5 1e-5"/>
        <geom type="box" size="0.02 0.02 {sole / 2}" pos="0 0 {sole / 2}" solref="{soft} 1"
              mass="0"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="y" gear="1"/></actuator>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_hop(mm, x0, forces, t_hop):
    """Step the MJCF model through the hop with the same zero-order-hold force."""
    import mujoco

    d = mujoco.MjData(mm)
    d.qpos[:], d.qvel[:] = x0[:3], x0[3:]
    dt = mm.opt.timestep
    per = round(PERIOD / dt)
    for i in range(round(t_hop / dt)):
        if i % per == 0:
            k = i // per
            d.ctrl[0] = forces[k] if k < len(forces) else 0.0
        mujoco.mj_step(mm, d)
    return d.qpos.copy()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--batch", type=int, default=1000, help="robots of the batch mode")
    a = ap.parse_args()
    model = HopperModel(default_params("double"))
    x0 = apex_state(model, 0.3)
    duration = 0.75
    forces = hop_forces(duration)
    sim = HybridSimulator(model, x0)
    fast = FastSimulator(model, x0)

    def exact():
        sim.reset(x0)
        return sim.run(ZeroOrderHold(forces, PERIOD), duration, max_apex=1)

    def compiled():
        fast.reset(x0)
        return fast.run(ZeroOrderHold(forces, PERIOD), duration, max_apex=1)

    compiled()  # compiles (or loads numba's cache) outside the timing

    t0 = time.perf_counter()
    tr = exact()
    cold = time.perf_counter() - t0
    t_hop = tr.t[-1]

    def reference():
        return reference_simulate(model, x0, forces, PERIOD, t_hop, rtol=1e-10, atol=1e-12)

    # The solvers take turns (a drift of the machine's speed hits all of them alike). Each
    # timed call follows an untimed one of the same solver, so it finds its tables in the
    # cache as a running node does; the kernel's first call after the other solvers' work is
    # timed too (its cold-cache figure).
    exact_times, ref_times, fast_times, fast_cold = [], [], [], []

    def timed(f, times):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
        return out

    for _ in range(a.repeats):
        exact()
        tr = timed(exact, exact_times)
        timed(compiled, fast_cold)
        trf = timed(compiled, fast_times)
        reference()
        _ts, xs, _evs = timed(reference, ref_times)
    te, tref = statistics.median(exact_times), statistics.median(ref_times)
    tf, tf_cold = statistics.median(fast_times), statistics.median(fast_cold)
    err = float(np.abs(tr.x[-1, :3] - xs[-1, :3]).max())
    err_fast = float(np.abs(trf.x[-1, :3] - xs[-1, :3]).max())
    figures = {
        "hop_duration_s": round(t_hop, 6),
        "events": len(tr.events),
        "exact_wall_ms_median": round(te * 1e3, 3),
        "exact_wall_ms_cold": round(cold * 1e3, 3),
        "exact_realtime_factor": round(t_hop / te, 1),
        "solve_ivp_wall_ms_median": round(tref * 1e3, 3),
        "solve_ivp_realtime_factor": round(t_hop / tref, 2),
        "speedup_vs_solve_ivp": round(tref / te, 1),
        "final_position_difference_m": err,
        "kernel_wall_ms_median": round(tf * 1e3, 3),
        "kernel_wall_ms_cold_cache_median": round(tf_cold * 1e3, 3),
        "kernel_realtime_factor": round(t_hop / tf, 1),
        "kernel_speedup_vs_python_path": round(te / tf, 1),
        "kernel_final_position_difference_m": err_fast,
        "kernel_at_1000x_within_1e-6_m": t_hop / tf >= 1000 and err_fast <= 1e-6,
        "repeats": a.repeats,
    }
    print(f"one {t_hop:.3f} s hop (apex to apex), {len(tr.events)} events, 1 kHz ZOH input")
    print(f"{'solver':<28}{'median ms':>12}{'x real time':>14}")
    print(f"{'exact, Python path':<28}{te * 1e3:>12.2f}{t_hop / te:>14.0f}")
    label = "exact, compiled kernel"
    print(f"{label:<28}{tf * 1e3:>12.2f}{t_hop / tf:>14.0f}   error {err_fast:.2e} m")
    label = "  its first call after others"
    print(f"{label:<28}{tf_cold * 1e3:>12.2f}{t_hop / tf_cold:>14.0f}   (cold cache)")
    print(f"{'solve_ivp DOP853 + events':<28}{tref * 1e3:>12.2f}{t_hop / tref:>14.1f}")
    print(f"speed-up {tref / te:.1f}x; final positions differ by {err:.2e} m")
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("mujoco not installed: its rows are left out")
    else:
        q_exact = tr.x[-1, :3]
        for dt in (1e-4, 1e-5):
            mm = mujoco_model(model.params, dt)
            times = []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                q = mujoco_hop(mm, x0, forces, t_hop)
                times.append(time.perf_counter() - t0)
            tm = statistics.median(times)
            e_mj = float(np.abs(q - q_exact).max())
            tag = f"mujoco_dt_{dt:.0e}"
            figures[f"{tag}_wall_ms_median"] = round(tm * 1e3, 3)
            figures[f"{tag}_realtime_factor"] = round(t_hop / tm, 1)
            figures[f"{tag}_position_error_m"] = e_mj
            # Faster than MuJoCo while at least 100x more accurate (the kernel, as the node runs).
            figures[f"exact_faster_at_100x_accuracy_vs_{tag}"] = tf < tm and 100 * err_fast <= e_mj
            label = f"MuJoCo, dt {dt:g} s"
            print(f"{label:<28}{tm * 1e3:>12.2f}{t_hop / tm:>14.1f}   error {e_mj:.2e} m")
    batch(model, forces, t_hop, a, figures)
    print(json.dumps(figures))


def batch_models(base, n, rng):
    """n models, each with stiffnesses, dampings and masses within 10 % of ``base``'s."""
    names = ("k_p", "k_s", "c_b", "c_p", "c_s", "m_body", "m_mover", "m_foot")
    return [
        HopperModel(base.replace(**{k: getattr(base, k) * rng.uniform(0.9, 1.1) for k in names}))
        for _ in range(n)
    ]


def batch(model, forces, t_hop, a, figures):
    """N robots, each its own parameter set (stiffnesses, dampings, masses within 10 %), one hop
    of the same held forces from the 0.3 m apex; simulated seconds per wall second (median of
    the repeats), and the robots checked against the Python path one by one (a sample)."""
    rng = np.random.default_rng(0)
    models = batch_models(model.params, a.batch, rng)
    x0s = [apex_state(m, 0.3) for m in models]
    t0 = time.perf_counter()
    tbs = stacked_tables(models, PERIOD)
    t_tables = time.perf_counter() - t0
    run_stacked(tbs, x0s[:2], forces, PERIOD, 1)  # compile outside the timing
    times, out = [], None
    for _ in range(max(3, a.repeats // 2)):
        t0 = time.perf_counter()
        out = run_stacked(tbs, x0s, forces, PERIOD, max_apex=1)
        times.append(time.perf_counter() - t0)
    tb = statistics.median(times)
    x, t, _d, _h, _apex, status = out
    sim_s = float(t.sum())
    worst = 0.0
    for i in rng.choice(a.batch, 5, replace=False):
        ref = HybridSimulator(models[i], x0s[i]).run(
            ZeroOrderHold(forces, PERIOD), len(forces) * PERIOD, max_apex=1
        )
        worst = max(worst, float(np.abs(ref.x[-1] - x[i]).max()))
    figures.update(
        {
            "batch_robots": a.batch,
            "batch_wall_s_median": round(tb, 4),
            "batch_simulated_s_per_wall_s": round(sim_s / tb, 1),
            "batch_tables_s": round(t_tables, 2),
            "batch_all_ok": bool((status == 0).all()),
            "batch_vs_python_path_m": worst,
            "batch_mean_hop_s": round(sim_s / a.batch, 4),
        }
    )
    print(
        f"batch: {a.batch} robots, one hop each: {tb * 1e3:.1f} ms -> "
        f"{sim_s / tb:.0f} simulated s per wall s (tables {t_tables:.2f} s once); "
        f"5 robots against the Python path: {worst:.1e} m"
    )


if __name__ == "__main__":
    main()
