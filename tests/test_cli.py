"""Every executable as a user meets it on the command line: ``--help`` prints usage and exits
without starting anything, an unknown argument is refused, a bad output path or a signal ends
a command cleanly (no traceback, the bringup still writes its summary)."""

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = sorted(p for p in (ROOT / "install").glob("*/lib/*/*") if p.is_file())
NODES = {
    "sim_node",
    "estimator_node",
    "controller_node",
    "monitor_node",
    "bridge_node",
    "composed",
    "record",
    "live_view",
}


def test_every_executable_is_found():
    names = {p.name for p in EXECUTABLES}
    assert NODES <= names and {"bringup", "reproduce", "hardware_emulator"} <= names, names


@pytest.mark.parametrize("exe", EXECUTABLES, ids=lambda p: p.name)
def test_help_prints_usage_and_exits_without_starting(exe, ros, ros_env):
    t0 = time.monotonic()
    r = subprocess.run(
        [str(exe), "--help"], env=ros_env, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage" in r.stdout.lower() and "Traceback" not in r.stderr, r.stdout[:500]
    assert time.monotonic() - t0 < 30
    # Nothing joined the graph (a node would have stayed: the test's own node sees the rest).
    names = {n for n, _ns in ros.get_node_names_and_namespaces()} - {ros.get_name()}
    assert not names, names


@pytest.mark.parametrize("name", sorted(NODES))
def test_unknown_arguments_are_refused(name, ros_env):
    exe = next(p for p in EXECUTABLES if p.name == name)
    args = ["--out", "/tmp/unused"] if name == "record" else []
    r = subprocess.run(
        [str(exe), *args, "--bogus"], env=ros_env, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2, (r.stdout[-500:], r.stderr[-500:])
    assert "unrecognized arguments: --bogus" in r.stderr and "Traceback" not in r.stderr


def test_record_into_an_impossible_path_fails_cleanly(tmp_path, ros_env):
    exe = next(p for p in EXECUTABLES if p.name == "record")
    (tmp_path / "afile").write_text("x")
    for out in (tmp_path / "afile" / "bag", Path("/proc/hopper_bag")):
        r = subprocess.run(
            [str(exe), "--out", str(out)], env=ros_env, capture_output=True, text=True, timeout=60
        )
        assert r.returncode == 2 and "cannot record into" in r.stderr, r.stderr[-1000:]
        assert "Traceback" not in r.stderr


def test_bringup_stops_on_sigterm_and_still_writes_its_summary(tmp_path, ros_env):
    from hopper_ros.node_util import TEARDOWN_ALARM

    exe = next(p for p in EXECUTABLES if p.name == "bringup")
    out = tmp_path / "summary.json"
    traj = tmp_path / "traj"
    p = subprocess.Popen(
        [str(exe), "--hops", "200", "--trajectory-dir", str(traj), "--json", str(out)],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(12.0)  # the graph starts and hops (a few hops at most)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, (stdout[-1500:], stderr[-1500:])
    assert "Traceback" not in stderr, stderr[-3000:]
    s = json.loads(out.read_text())
    assert s["interrupted"] == "SIGTERM" and not s["ok"] and s["hops"], s
    # Every node left cleanly, or left the robot safe and was then ended by its teardown alarm
    # (a stall in the middleware's teardown, rare): the summary reports that as a forced exit.
    codes = s["exit_codes"]
    assert set(codes.values()) <= {0, -signal.SIGINT, TEARDOWN_ALARM}, (codes, stderr[-3000:])
    assert s["forced_exits"] == sorted(r for r, c in codes.items() if c == TEARDOWN_ALARM), s


def test_a_bridge_that_cannot_configure_at_autostart_says_why_and_exits(tmp_path, ros_env):
    """No link key, or a broken parameter file: the reason, exit code 2, no node left."""
    exe = next(p for p in EXECUTABLES if p.name == "bridge_node")
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: double\nk_s: 1\n")
    for params, reason in (
        ([], "no link key"),
        (["insecure:=true", f"parameter_file:={bad}"], "missing parameter"),
    ):
        args = ["--ros-args", "-p", "autostart:=true", "-p", "local_port:=27557"]
        for p in params:
            args += ["-p", p]
        r = subprocess.run(
            [str(exe), *args], env=ros_env, capture_output=True, text=True, timeout=60
        )
        assert r.returncode == 2 and reason in r.stdout + r.stderr, (r.stdout, r.stderr)
        assert "BridgeNode: configure failed" in r.stdout + r.stderr


# Arguments that keep each executable busy for a while (the others need none).
BUSY_ARGS = {
    "record": ["--out", "{tmp}/bag"],
    "analyze_bag": ["--bag", "{tmp}/none", "--out", "{tmp}/analysis"],
    "study": ["design", "--out", "{tmp}/study"],
    "reproduce": ["--out", "{tmp}/reproduce"],
    "optimize": ["--out", "{tmp}/traj", "--force"],
    "playback": ["--trajectory", "{tmp}/none.npz", "--out", "{tmp}/pb"],
    "identify": ["--bag", "{tmp}/none", "--out", "{tmp}/id"],
    "drop_test": ["--out", "{tmp}/drop"],
    "simulate": ["--out", "{tmp}/sim"],
    "bringup": ["--trajectory-dir", "{tmp}/traj", "--json", "{tmp}/b.json"],
    "hardware_emulator": ["--insecure", "--port", "0"],
    "params": ["check"],
}


@pytest.mark.parametrize("exe", EXECUTABLES, ids=lambda p: p.name)
def test_ctrl_c_at_any_moment_of_a_start_up_is_one_line_not_a_traceback(exe, ros_env, tmp_path):
    """SIGINT while the command imports, starts its nodes or computes: it ends within
    seconds with a clean code (0, 2 or 130) and no KeyboardInterrupt traceback."""
    args = [a.format(tmp=tmp_path) for a in BUSY_ARGS.get(exe.name, [])]
    for delay in (0.3, 1.5):
        p = subprocess.Popen(
            [str(exe), *args], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        try:
            _out, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            _out, err = p.communicate()
            pytest.fail(f"{exe.name}: still running 30 s after SIGINT at {delay} s")
        # (a solver's own one-line warning of the interrupt may come before the command's)
        raised = any(line.startswith("KeyboardInterrupt") for line in err.splitlines())
        assert "Traceback" not in err and not raised, (delay, err[-1500:])
        assert p.returncode in (0, 1, 2, 130, -signal.SIGINT), (delay, p.returncode, err[-800:])
