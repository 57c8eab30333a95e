"""The live view over a real graph: a Foxglove WebSocket client subscribes while the robot
hops, and decodes the scene, the state and the Poincaré report."""

import socket
import subprocess
from pathlib import Path

from foxglove_client import collect

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "install/hopper_bringup/lib/hopper_bringup/bringup"
TOPICS = ["/hopper/scene", "/hopper/state", "/hopper/poincare"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_foxglove_client_sees_the_robot_hop(ros_env, tmp_path):
    port = free_port()
    cmd = [str(BRINGUP), "--hops", "40", "--composed", "--no-evaluate", "--live-view", str(port)]
    cmd += ["--trajectory-dir", str(tmp_path / "traj"), "--timeout", "200"]
    p = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, text=True)
    try:
        info, channels, got = collect(f"ws://127.0.0.1:{port}", TOPICS, seconds=8.0)
    finally:
        out = p.communicate(timeout=240)[0]
    assert p.returncode == 0, out[-3000:]
    assert info["metadata"]["fg-library"].startswith("foxglove-sdk")
    assert channels["/hopper/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/hopper/state"]["encoding"] == "json"
    scenes, states = got["/hopper/scene"], got["/hopper/state"]
    assert len(scenes) >= 20 and len(states) >= 20, (len(scenes), len(states))
    # At most the live view's rate (30 Hz) on the wire, whatever the graph's speed.
    span = scenes[-1][0] - scenes[0][0]
    assert len(scenes) / span < 40, len(scenes) / span
    # The scene: ground, body, mover, foot; the body box sits on the state's z_b; both springs.
    labels = set()
    for _, _, scene in scenes:
        (entity,) = scene["entities"]
        assert entity["id"] == "hopper" and entity["frame_id"] == "world"
        assert len(entity["cubes"]) == 4 and len(entity["lines"]) == 2
        labels.add(entity["texts"][0]["text"])
    body_z = [s["entities"][0]["cubes"][1]["pose"]["position"]["z"] for _, _, s in scenes]
    z_b = [s["z_b"] for _, _, s in states]
    assert abs(min(body_z) - min(z_b) - 0.02) < 0.02 and max(body_z) > min(body_z) + 0.2
    assert any(label.startswith("flight") for label in labels)
    assert any(label.startswith("stance") for label in labels)
    assert max(s["actuator_force"] for _, _, s in states) > 20.0  # the stance force, for plots
    reports = got["/hopper/poincare"]
    assert reports and all("max_modulus" in r for _, _, r in reports)
    assert abs(reports[-1][2]["target_clearance"] - 0.3) < 1e-9


def test_the_shipped_layout_is_the_generated_one():
    from hopper_bringup.foxglove_layout import layout_json

    shipped = (ROOT / "docs/foxglove_layout.json").read_text()
    assert shipped.strip() == layout_json().strip()
    for topic in TOPICS:
        assert topic in shipped
