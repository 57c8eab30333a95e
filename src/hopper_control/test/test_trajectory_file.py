"""Trajectory files: round trip, versioning and the parameter check."""

import numpy as np
import pytest

from hopper_control.trajectory_file import (
    ParameterMismatchWarning,
    TrajectoryFileError,
    content_hash,
    load_trajectory,
    save_trajectory,
)
from hopper_description.model import HopperModel
from hopper_description.parameters import default_params
from hopper_planning.optimizer import solve_hop


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    model = HopperModel(default_params("double"))
    hop = solve_hop(model, 0.3)
    path = tmp_path_factory.mktemp("traj") / "double_0.30.npz"
    save_trajectory(path, hop, model)
    return path, hop, model


def test_round_trip(saved):
    path, hop, model = saved
    tf = load_trajectory(path, model.params)
    assert tf.model == "double" and tf.cycle == "double_paper" and tf.clearance == 0.3
    assert tf.parameter_hash == model.params.hash
    assert tf.cost == pytest.approx(hop.cost) and tf.f_max == pytest.approx(hop.f_max)
    np.testing.assert_allclose(tf.apex_state, hop.apex_state)
    assert tf.hold_force < 0  # the constant pull that keeps the mover locked in any flight
    assert tf.force_at(0.0) >= 0  # D1 -> D3: non-negative force at touchdown
    assert tf.force_at(-1.0) == tf.hold_force and tf.force_at(10.0) == tf.u[-1]
    # In the locked flight the profile pulls the least that holds the mover: between the
    # margin and the constant hold, and far less on average.
    flight = tf.tau > tf.tau_apex - 0.1
    assert np.all(tf.u[flight] <= -10.0 + 1e-9) and np.all(tf.u[flight] >= tf.hold_force - 1e-9)
    assert np.mean(tf.u[flight] ** 2) < 0.2 * tf.hold_force**2
    assert tf.solver["success"]
    assert tf.hop.durations == pytest.approx(hop.durations)


def test_other_parameters_fail_or_warn(saved):
    path, _hop, model = saved
    other = model.params.replace(k_s=7000.0)
    with pytest.raises(TrajectoryFileError, match="made for parameters"):
        load_trajectory(path, other)
    with pytest.warns(ParameterMismatchWarning):
        load_trajectory(path, other, strict=False)


def test_bad_files(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(TrajectoryFileError, match="not a readable"):
        load_trajectory(bad)
    np.savez(tmp_path / "y.npz", a=1)
    with pytest.raises(TrajectoryFileError, match="not a hopper_trajectory"):
        load_trajectory(tmp_path / "y.npz")


@pytest.mark.parametrize(
    "change, match",
    [
        ({"tau": np.zeros(0), "u": np.zeros(0), "y_ref": np.zeros(0), "yd_ref": np.zeros(0)},
         "at least 2 samples"),
        ({"u": "short"}, "u has shape"),
        ({"u": "nan"}, "not finite"),
        ({"u": "big"}, "exceeds the robot's peak force"),
        ({"tau": "shuffled"}, "uniform grid"),
        ({"hold_force": 5.0}, "pull"),
        ({"phase_nodes": "wrong"}, "phase"),
        ({"apex_state": np.zeros(3)}, "apex_state"),
    ],
)  # fmt: skip
def test_a_file_with_matching_hash_but_broken_arrays_is_refused(saved, tmp_path, change, match):
    """The hashes matching is not enough: a file whose arrays the controller cannot index (or
    whose force the actuator cannot give) is refused at load, before it could play (even
    with its content hash made anew, as a faulty writer would)."""
    path, _hop, model = saved
    d = dict(np.load(path, allow_pickle=False))
    for k, v in change.items():
        if isinstance(v, str):
            a = d[k].copy()
            if v == "short":
                a = a[:-3]
            elif v == "nan":
                a[len(a) // 2] = np.nan
            elif v == "big":
                a[len(a) // 2] = 2 * model.params.f_peak
            elif v == "shuffled":
                a[[3, 4]] = a[[4, 3]]
            elif v == "wrong":
                a[0] += 5
            d[k] = a
        else:
            d[k] = v
    d["content_hash"] = content_hash(d)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **d)
    with pytest.raises(TrajectoryFileError, match=match):
        load_trajectory(bad, model.params)


def test_an_edited_force_sample_is_refused_by_the_content_hash(saved, tmp_path):
    path, _hop, model = saved
    d = dict(np.load(path, allow_pickle=False))
    d["u"] = d["u"].copy()
    d["u"][len(d["u"]) // 3] = 449.9  # within the peak force: only the hash can tell
    edited = tmp_path / "edited.npz"
    np.savez(edited, **d)
    with pytest.raises(TrajectoryFileError, match=r"content hash .* does not match its content"):
        load_trajectory(edited, model.params)
    assert load_trajectory(path, model.params).u[len(d["u"]) // 3] != 449.9


def test_hostile_files_are_refused_before_they_are_read(tmp_path):
    """A FIFO (would block), a device (never ends), an oversized file, and a small archive
    whose member decompresses to 400 MB: refused with the reason, nothing large read."""
    import os

    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    with pytest.raises(TrajectoryFileError, match="not a regular file"):
        load_trajectory(fifo)
    with pytest.raises(TrajectoryFileError, match="not a regular file"):
        load_trajectory("/dev/zero")
    big = tmp_path / "big.npz"
    with open(big, "wb") as f:
        f.truncate(17 << 20)
    with pytest.raises(TrajectoryFileError, match="over the limit"):
        load_trajectory(big)
    bomb = tmp_path / "bomb.npz"
    np.savez_compressed(bomb, u=np.zeros(50_000_000))
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(TrajectoryFileError, match=r"member 'u' of shape .* over the limit"):
        load_trajectory(bomb)
