"""Drop-test identification over the graph: simulated zero-current drops with the default
sensor noise, recorded as bags, fitted from a wrong start to within 3 % of the true values."""

import json
import subprocess
from pathlib import Path

import yaml

from hopper_description.parameters import config_dir, default_params, load_params, robot_fields

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "install/hopper_bringup/lib/hopper_bringup"


def test_fit_from_drop_bags_within_3_percent(ros_env, tmp_path):
    r = subprocess.run(
        [
            str(LIB / "drop_test"),
            "--heights",
            "0.1,0.3",
            "--seconds",
            "1.2",
            "--out",
            str(tmp_path / "drops"),
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    start = robot_fields(yaml.safe_load((config_dir() / "double_spring.yaml").read_text()))
    start.update(k_p=8100 * 1.15, k_s=7400 * 0.9, c_b=1.5 * 1.4, c_p=4.9 * 0.7, c_s=5.6 * 1.3)
    (tmp_path / "start.yaml").write_text(yaml.safe_dump(start))
    bags = sorted(str(p) for p in (tmp_path / "drops").iterdir() if p.is_dir())
    r = subprocess.run(
        [
            str(LIB / "identify"),
            "--bags",
            *bags,
            "--out",
            str(tmp_path / "fit"),
            "--start",
            str(tmp_path / "start.yaml"),
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    fit = json.loads((tmp_path / "fit" / "fit.json").read_text())
    true = default_params("double")
    for name, v in fit["values"].items():
        assert abs(v / getattr(true, name) - 1) <= 0.03, (name, v)
        assert fit["ci95_half_width"][name] < 0.03 * getattr(true, name)
    fitted = load_params(tmp_path / "fit" / "fitted.yaml")  # a valid parameter file
    assert abs(fitted.k_s / true.k_s - 1) <= 0.03
    assert (tmp_path / "fit" / "fit.png").stat().st_size > 5000


def test_identify_rejects_a_bad_bag(ros_env, tmp_path):
    (tmp_path / "nobag").mkdir()
    r = subprocess.run(
        [str(LIB / "identify"), "--bags", str(tmp_path / "nobag"), "--out", str(tmp_path / "o")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "identify:" in r.stderr
