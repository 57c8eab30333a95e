"""Files a careless user or an attacker hands the suite: every loader refuses them within
seconds with the reason and exit code 2, never a traceback, never gigabytes of memory or a
hang: parameter files through the suite's loader (``params check``, ``parameter_file``) and
through ``--params-file`` (checked before ROS's own parser reads it), trajectory files
(the controller's ``load_trajectory`` service) and the nodes' unknown parameters."""

import os
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "install/hopper_sim/lib/hopper_sim/sim_node"
PARAMS = ROOT / "install/hopper_description/lib/hopper_description/params"
ROBOT = ROOT / "src/hopper_description/config/double_spring.yaml"


def hostile(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, what the refusal says)."""
    text = ROBOT.read_text()
    files = {}

    def put(name, data, reason):
        f = tmp_path / name
        f.write_bytes(data if isinstance(data, bytes) else data.encode())
        files[name] = (f, reason)

    laughs = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for i in range(1, 10):
        laughs += f"{chr(97 + i)}: &{chr(97 + i)} [{', '.join(['*' + chr(96 + i)] * 9)}]\n"
    put("laughs.yaml", laughs, "aliases are not allowed")
    put("deep.yaml", "a: " + "[" * 100_000 + "]" * 100_000 + "\n", "nested more than 32")
    put("twice.yaml", text.replace("k_s: 7400.0", "k_s: 7400.0\n    k_s: 7000.0"), "given twice")
    put("unknown.yaml", text.replace("k_s: 7400.0", "k_s: 7400.0\n    k_z: 1.0"), "k_z")
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(50 << 20)
    files["big.yaml"] = (big, "over the limit")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    files["fifo.yaml"] = (fifo, "not a regular file")
    files["zero"] = (Path("/dev/zero"), "not a regular file")
    files["missing.yaml"] = (tmp_path / "missing.yaml", "No such file")
    return files


def run(cmd, env, timeout=60):
    t0 = time.monotonic()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    return r, time.monotonic() - t0


def test_params_check_refuses_every_hostile_file(tmp_path, ros_env):
    for name, (f, reason) in hostile(tmp_path).items():
        r, took = run([str(PARAMS), "check", str(f)], ros_env)
        out = r.stdout + r.stderr
        assert r.returncode == 2 and reason in out and "Traceback" not in out, (name, out[-800:])
        assert took < 15, (name, took)


@pytest.mark.parametrize("how", ["params_file", "parameter_file"])
def test_a_node_refuses_every_hostile_file_before_it_starts(tmp_path, ros_env, how):
    for name, (f, reason) in hostile(tmp_path).items():
        if how == "params_file":
            cmd = [str(SIM), "--ros-args", "--params-file", str(f)]
        else:
            cmd = [str(SIM), "--ros-args", "-p", f"parameter_file:={f}"]
        r, took = run(cmd, ros_env)
        out = r.stdout + r.stderr
        assert r.returncode == 2 and reason in out and "Traceback" not in out, (name, out[-800:])
        assert took < 20, (name, took)


def test_an_unknown_parameter_of_a_named_node_is_refused(tmp_path, ros_env):
    f = tmp_path / "node.yaml"
    f.write_text("hopper_sim:\n  ros__parameters:\n    mode: lockstep\n    watchdog_timout: 0.02\n")
    r, _ = run([str(SIM), "--ros-args", "--params-file", str(f)], ros_env)
    out = r.stdout + r.stderr
    assert r.returncode == 2 and "unknown parameter(s) ['watchdog_timout']" in out, out[-800:]
    assert "Traceback" not in out


def test_commands_name_a_bad_parameter_file_or_a_taken_port_without_a_traceback(tmp_path, ros_env):
    import socket

    lib = ROOT / "install"
    missing = tmp_path / "missing.yaml"
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        cases = [
            ([lib / "hopper_bringup/lib/hopper_bringup/bringup", "--params", missing], "bringup"),
            (
                [lib / "hopper_hardware/lib/hopper_hardware/hardware_emulator", "--insecure",
                 "--params", missing],
                "hardware_emulator",
            ),
            (
                [lib / "hopper_planning/lib/hopper_planning/reproduce", "--out", tmp_path / "r",
                 "--single-params", missing],
                "reproduce",
            ),
            (
                [lib / "hopper_bringup/lib/hopper_bringup/drop_test", "--out", tmp_path / "d",
                 "--params", missing],
                "drop_test",
            ),
        ]  # fmt: skip
        for cmd, prog in cases:
            r, _ = run([str(c) for c in cmd], ros_env)
            out = r.stdout + r.stderr
            assert r.returncode == 2 and f"{prog}: {missing}" in out, out[-800:]
            assert "Traceback" not in out
        emulator = lib / "hopper_hardware/lib/hopper_hardware/hardware_emulator"
        r, _ = run([str(emulator), "--insecure", "--port", str(port)], ros_env)
        out = r.stdout + r.stderr
        assert r.returncode == 2 and f"cannot open udp/{port}" in out, out[-800:]
        assert "Traceback" not in out
    finally:
        taken.close()
