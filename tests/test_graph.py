"""System tests of the node graph over real processes (lockstep, isolated DDS domain).

Each test starts the bringup (which starts the simulator, estimator, controller and monitor as
separate processes) and checks its JSON summary: hop heights from ground truth, the monitor's
last report, the estimator's accuracy against ground truth.
"""

import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"


@pytest.fixture(scope="module")
def traj_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("trajectories")


def bringup_command(traj_dir, out, timeout: float, *args) -> list[str]:
    """The bringup writing its summary to ``out``, ending itself after ``timeout`` [s]."""
    return [
        str(BRINGUP),
        "--trajectory-dir",
        str(traj_dir),
        "--json",
        str(out),
        "--timeout",
        str(timeout),
        *args,
    ]


def bringup(env, traj_dir, tmp_path, *args, timeout=240):
    out = tmp_path / "summary.json"
    cmd = bringup_command(traj_dir, out, timeout - 20, *args)
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads(out.read_text())
    s["_returncode"], s["_stdout"], s["_stderr"] = r.returncode, r.stdout, r.stderr
    return s


def assert_ok(s):
    assert s["_returncode"] == 0 and s["ok"], s["_stdout"][-2000:] + s["_stderr"][-3000:]


def true_apexes(s, after=0):
    return [(h["hop"], h["apex_clearance_true_m"]) for h in s["hops"] if h["hop"] > after]


def test_double_spring_holds_0_3_m_and_is_stable(ros_env, traj_dir, tmp_path):
    s = bringup(
        ros_env, traj_dir, tmp_path, "--model", "double", "--clearance", "0.3", "--hops", "20"
    )
    assert_ok(s)
    apexes = true_apexes(s, after=5)
    assert len(apexes) >= 15
    for hop, h in apexes:
        assert abs(h - 0.3) <= 0.01, (hop, h)
    # The 1 kHz loop holds the optimum: the steady apex (mean of hops 10-20) within 1 mm.
    steady = [h for hop, h in apexes if 10 <= hop <= 20]
    assert len(steady) >= 10 and abs(sum(steady) / len(steady) - 0.3) <= 1e-3, apexes
    # Without kicks the hops barely differ: the monitor's fit is valid only with spread, and
    # its |lambda| is a stability estimate only when valid (the kicked test below checks it).
    p = s["poincare"]
    assert p["estimate_valid"] or max(steady) - min(steady) < 5e-4, (p, steady)
    assert not p["estimate_valid"] or p["max_modulus"] < 1.0, p
    # The estimator against ground truth: >= 99 % of samples in the true domain, touchdown
    # detected within two control periods.
    e = s["estimator"]
    assert e["domain_agreement"] >= 0.99 and e["samples_compared"] > 5000, e
    assert e["touchdown_delay_s_max"] <= 2e-3, e
    assert set(s["exit_codes"].values()) <= {0, -2}


def test_pipelined_lockstep_plays_the_same_hop(ros_env, traj_dir, tmp_path):
    """Lockstep with an actuation delay of two periods: the simulator steps while the answers
    to its last two samples are on their way (three samples in flight over the topics), each
    answer acting two periods after its sample as the controller leads by; no answer is lost
    or late and the hop is the unpipelined one (its apexes within 0.1 mm of the target)."""
    s = bringup(ros_env, traj_dir, tmp_path, "--hops", "12", "--actuation-periods", "2")
    assert_ok(s)
    apexes = true_apexes(s, after=4)
    assert len(apexes) >= 7
    for hop, h in apexes:
        assert abs(h - 0.3) <= 1e-4, (hop, h)
    sim = s["diagnostics"]["hopper_sim: simulator"]["values"]
    assert int(sim["cmd_missing"]) == 0 and int(sim["cmd_late"]) == 0, sim
    assert s["estimator"]["domain_agreement"] >= 0.99, s["estimator"]


def test_single_spring_needs_pd_on_y(ros_env, traj_dir, tmp_path):
    open_loop = bringup(ros_env, traj_dir, tmp_path, "--model", "single", "--hops", "14")
    # A hop without a true apex (the robot never left the ground) counts as a failed hop.
    errors = [abs(h - 0.3) if h is not None else 1.0 for _hop, h in true_apexes(open_loop, 5)]
    p = open_loop["poincare"]
    fails = max(errors) > 0.05 or (p["estimate_valid"] and p["max_modulus"] >= 1.0)
    assert fails, errors
    pd = bringup(ros_env, traj_dir, tmp_path, "--model", "single", "--hops", "20", "--pd")
    assert_ok(pd)
    apexes = true_apexes(pd, after=9)
    errors = [abs(h - 0.3) for _hop, h in apexes]
    assert len(errors) >= 10 and max(errors) <= 0.005, apexes  # holds the height
    steady = [h for _hop, h in apexes]  # hops 10-20: within 2 mm on average
    assert abs(sum(steady) / len(steady) - 0.3) <= 2e-3, apexes


def test_monitor_agrees_with_the_offline_map_of_the_same_loop(ros_env, traj_dir, tmp_path):
    """The Poincare monitor over the lockstep graph, excited by the simulator's kicks (5 mm
    every 4th apex, a known input it leaves out of the fit), against the apex return map of
    the same 1 kHz loop computed offline from the same trajectory file."""
    from hopper_control.trajectory_file import load_trajectory, trajectory_path
    from hopper_description.model import HopperModel
    from hopper_description.parameters import default_params
    from hopper_planning.closed_loop import loop_return_map

    s = bringup(
        ros_env, traj_dir, tmp_path, "--model", "double", "--hops", "32", "--perturb-every", "4",
        "--no-regulation",
    )  # fmt: skip
    p = s["poincare"]
    assert p["estimate_valid"], p
    assert p["section_names"] == ["z_b"], p  # the open loop: the robot's state alone
    params = default_params("double")
    tf = load_trajectory(trajectory_path(traj_dir, "double", 0.3), params)
    offline = loop_return_map(HopperModel(params), tf).max_modulus
    assert abs(p["max_modulus"] - offline) <= 0.1, (p["max_modulus"], offline)


def test_a_robot_whose_model_is_wrong_hops_at_the_height_asked_for(ros_env, traj_dir, tmp_path):
    """The simulated robot as built (dampings ×1.5, k_s ×0.9; 16 cm low open loop) while the
    estimator and controller believe the model: the apex regulator holds 0.3 m within 2 mm
    over hops 15-30, and a switch to 0.2 m at hop 30 settles within 2 mm in 8 hops."""
    from hopper_description.parameters import config_dir

    s = bringup(
        ros_env, traj_dir, tmp_path, "--robot-params",
        str(config_dir() / "double_spring_as_built.yaml"), "--hops", "38", "--switch", "30:0.2",
    )  # fmt: skip
    assert_ok(s)
    ap = dict(true_apexes(s))
    held = [ap.get(h) for h in range(15, 31)]
    assert all(h is not None and abs(h - 0.3) <= 2e-3 for h in held), held
    settled = [ap.get(h) for h in range(38, 39)] + [ap.get(h) for h in range(36, 38)]
    assert all(h is not None and abs(h - 0.2) <= 2e-3 for h in settled), ap
    assert s["poincare"]["target_clearance"] == pytest.approx(0.2)


def test_the_replanner_identifies_the_robot_and_its_hop_plays_from_an_apex(
    ros_env, traj_dir, tmp_path
):
    """The robot as built with the re-planner: its stiffnesses and dampings identified from
    5 hops' windows (within 2 % and 10 %), its hop re-optimized for them in the re-planner's
    process and played from an apex, the apex held within 2 mm through the switch, and the
    stance force the regulator needed (about 1.8 times the model's hop) no longer needed."""
    from hopper_description.parameters import config_dir, load_params

    built = config_dir() / "double_spring_as_built.yaml"
    # The fit runs against the wall clock, the lockstep graph faster than it (about 1.2 times
    # real time): 150 hops leave the fit a minute of wall time on a loaded machine.
    s = bringup(ros_env, traj_dir, tmp_path, "--robot-params", str(built), "--replan",
                "--hops", "150", timeout=500)  # fmt: skip
    assert_ok(s)
    d = s["diagnostics"]
    rp = d["hopper_replanner: re-planner"]
    assert rp["message"].startswith("playing the hop re-planned"), rp
    truth = load_params(built)
    for k, tol in (("k_p", 0.02), ("k_s", 0.02), ("c_b", 0.1), ("c_p", 0.1), ("c_s", 0.1)):
        value = float(rp["values"][k].split("±")[0])
        assert value == pytest.approx(getattr(truth, k), rel=tol), (k, rp["values"])
    ctl = d["hopper_controller: controller"]["values"]
    assert int(ctl["switches"]) == 1 and abs(float(ctl["stance_force_scale"]) - 1.0) < 0.05, ctl
    # (a true apex the evaluation did not receive, once in a loaded run, is left out)
    held = [h for hop, h in true_apexes(s, after=14) if hop <= 150 and h is not None]
    assert len(held) >= 120 and all(abs(h - 0.3) <= 2e-3 for h in held), held


def test_clearance_change_at_run_time_settles_at_the_new_height(ros_env, traj_dir, tmp_path):
    s = bringup(
        ros_env,
        traj_dir,
        tmp_path,
        "--model",
        "double",
        "--clearance",
        "0.2",
        "--hops",
        "22",
        "--switch",
        "5:0.4",
    )
    assert_ok(s)
    ap = dict(true_apexes(s))
    assert all(abs(ap[h] - 0.2) <= 0.01 for h in (3, 4, 5)), ap
    # the regulated loop: 0.2 m to 0.4 m within 2 mm ten hops after the switch (open loop,
    # |lambda| about 0.8 there, it was 2.5 cm off after 13)
    late = [ap[h] for h in sorted(ap) if h >= 15]
    assert len(late) >= 7 and all(abs(h - 0.4) <= 2e-3 for h in late), late
    assert s["poincare"]["target_clearance"] == pytest.approx(0.4)


def test_estimator_without_the_spring_sensor(ros_env, traj_dir, tmp_path):
    """The predecessor robot's sensor set (body height and mover only): the model-based filter
    still finds the domains; its accuracy is measured here and stated in the README."""
    s = bringup(
        ros_env, traj_dir, tmp_path, "--model", "double", "--hops", "8", "--sensor-set", "no_spring"
    )
    e = s["estimator"]
    assert e["domain_agreement"] >= 0.97, e
    assert e["touchdown_delay_s_max"] <= 6e-3, e


def test_two_namespaced_robots_hop_side_by_side(ros_env, ros, traj_dir, tmp_path):
    """Two lockstep graphs in one DDS domain, each in its namespace with its own clock: both
    hold the target, neither sees the other's samples, and there is no shared /clock."""
    import time

    optimize = ROOT / "install/hopper_planning/lib/hopper_planning/optimize"
    subprocess.run(  # the trajectory first, not twice at once
        [str(optimize), "--clearance", "0.3", "--out", str(traj_dir)], env=ros_env, check=True
    )
    runs = {}
    for ns in ("robot1", "robot2"):
        out = tmp_path / f"{ns}.json"
        cmd = [str(BRINGUP), "--namespace", ns, "--hops", "6", "--composed", "--no-evaluate"]
        cmd += ["--trajectory-dir", str(traj_dir), "--json", str(out), "--timeout", "200"]
        runs[ns] = (subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, text=True), out)
    seen = set()
    t0 = time.monotonic()
    while any(p.poll() is None for p, _ in runs.values()) and time.monotonic() - t0 < 230:
        seen |= {name for name, _ in ros.get_topic_names_and_types()}
        clock_publishers = ros.count_publishers("/clock")
        assert clock_publishers == 0, "a graph publishes the shared /clock"
        time.sleep(0.2)
    for ns, (p, out) in runs.items():
        stdout = p.communicate(timeout=30)[0]
        assert p.returncode == 0, stdout[-3000:]
        s = json.loads(out.read_text())
        apexes = [h["apex_clearance_true_m"] for h in s["hops"] if h["hop"] >= 2]
        assert len(apexes) >= 4 and all(abs(a - 0.3) < 0.01 for a in apexes), (ns, apexes)
        assert {f"/{ns}/clock", f"/{ns}/joint_states", f"/{ns}/hop_state"} <= seen, seen
    assert "/joint_states" not in seen
