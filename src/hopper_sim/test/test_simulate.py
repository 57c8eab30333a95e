"""The simulate command writes a readable trajectory, events and a plot; bad input fails clearly."""

import numpy as np

from hopper_sim.simulate import main


def test_simulate_writes_trajectory_and_plot(tmp_path, capsys):
    assert main(["--duration", "1.5", "--out", str(tmp_path)]) == 0
    line = capsys.readouterr().out
    assert "hops" in line and "real time" in line
    d = np.load(tmp_path / "trajectory.npz")
    assert d["q"].shape[1] == 3 and len(d["t"]) == len(d["domain"]) > 1000
    assert set(np.unique(d["domain"])) >= {2, 3}
    assert "touchdown" in set(d["event_kind"].tolist())
    assert (tmp_path / "simulation.png").stat().st_size > 10_000
    assert (tmp_path / "trajectory.csv").read_text().startswith("t_s,z_b_m")


def test_simulate_rejects_bad_parameter_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: double\nm_body: -1\n")
    assert main(["--params", str(bad), "--out", str(tmp_path)]) == 2
    assert "missing parameter" in capsys.readouterr().err


def test_simulate_rejects_pulse_above_peak_force(tmp_path, capsys):
    assert main(["--pulse", "900", "--out", str(tmp_path)]) == 2
    assert "f_peak" in capsys.readouterr().err
