"""Parameter table and YAML validation: good files load, bad files name field, value, range."""

import math

import pytest
import yaml

from hopper_description.parameters import (
    NAMES,
    PARAMETER_TABLE,
    ParameterError,
    config_dir,
    default_params,
    load_params,
    robot_fields,
    table_markdown,
)


def test_defaults_load_and_lie_in_their_table_ranges():
    for model in ("double", "single"):
        p = default_params(model)
        assert p.model == model
        for spec in PARAMETER_TABLE:
            assert spec.min <= getattr(p, spec.name) <= spec.max, spec.name
    assert default_params("single").k_p == 0.0
    assert default_params("double").k_p > 0.0


def test_table_defaults_equal_the_double_spring_file():
    p = default_params("double")
    for spec in PARAMETER_TABLE:
        assert getattr(p, spec.name) == pytest.approx(spec.default), spec.name


def test_hash_depends_on_values_only():
    a, b = default_params("double"), default_params("double")
    assert a.hash == b.hash and len(a.hash) == 16
    assert a.replace(k_s=7401.0).hash != a.hash


def _write(tmp_path, data):
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def _base():
    return robot_fields(yaml.safe_load((config_dir() / "double_spring.yaml").read_text()))


@pytest.mark.parametrize(
    "change, must_contain",
    [
        ({"m_body": -1.0}, ["m_body", "-1", "allowed range [0.01, 50] kg"]),
        ({"k_s": float("nan")}, ["k_s", "nan", "allowed range"]),
        ({"c_b": "soft"}, ["c_b", "'soft'", "allowed range"]),
        ({"c_p": True}, ["c_p", "True"]),
        ({"f_peak": 1e9}, ["f_peak", "1e+09", "[1, 10000] N"]),
        ({"delta_max": 2.0}, ["delta_max", "2", "allowed range [-1, 1] m"]),
        ({"y_stroke": 0.0}, ["y_stroke", "0", "allowed range [0.001, 1] m"]),
        ({"f_continuous": 500.0}, ["f_continuous", "500", "f_peak"]),
        ({"model": "triple"}, ["model", "triple", "double"]),
    ],
)
def test_bad_values_name_field_value_and_range(tmp_path, change, must_contain):
    data = _base()
    data.update(change)
    with pytest.raises(ParameterError) as e:
        load_params(_write(tmp_path, data))
    for s in must_contain:
        assert s in str(e.value), (s, str(e.value))


def test_range_of_motion_min_above_max(tmp_path):
    data = _base()
    data.update(delta_min=0.05, delta_max=0.02)
    with pytest.raises(ParameterError, match=r"'delta_min': value 0.05 m is not below delta_max"):
        load_params(_write(tmp_path, data))
    data.update(delta_min=0.01, delta_max=0.02)
    with pytest.raises(ParameterError, match="must contain the relaxed spring"):
        load_params(_write(tmp_path, data))


def test_missing_and_unknown_fields(tmp_path):
    data = _base()
    del data["k_s"]
    with pytest.raises(ParameterError, match=r"missing parameter\(s\) \['k_s'\]"):
        load_params(_write(tmp_path, data))
    data = _base()
    data["k_z"] = 1.0
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['k_z'\]"):
        load_params(_write(tmp_path, data))


def test_single_model_rejects_parallel_spring(tmp_path):
    data = robot_fields(yaml.safe_load((config_dir() / "single_spring.yaml").read_text()))
    data["k_p"] = 100.0
    with pytest.raises(ParameterError, match="k_p"):
        load_params(_write(tmp_path, data))


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(tmp_path / "nope.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text("m_body: [1, 2\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params(f)


def test_table_markdown_lists_every_parameter():
    md = table_markdown()
    assert all(f"`{n}`" in md for n in NAMES)
    assert not any(math.isnan(s.default) for s in PARAMETER_TABLE)


def test_message_fields_equal_the_table():
    msg = pytest.importorskip("hopper_msgs.msg")
    fields = set(msg.HopperParameters.get_fields_and_field_types())
    assert fields - {"model", "parameter_hash", "source"} == set(NAMES)


def test_params_command(tmp_path, capsys):
    from hopper_description.cli import main

    assert main(["table"]) == 0 and "`k_s`" in capsys.readouterr().out
    assert main(["check", str(config_dir() / "single_spring.yaml")]) == 0
    bad = _write(tmp_path, {**_base(), "m_foot": float("nan")})
    assert main(["check", str(bad)]) == 2
    assert "m_foot" in capsys.readouterr().err


def test_single_spring_set_is_the_double_without_the_parallel_spring_and_its_damping():
    """Paper Sec. III: the single-spring robot is the experiment's robot "with the absence of
    the second spring and its resulting damping on the motion of the mover"."""
    single, double = default_params("single"), default_params("double")
    assert single.k_p == 0.0 and single.c_p == 0.0
    assert single.as_dict() == {**double.as_dict(), "model": "single", "k_p": 0.0, "c_p": 0.0}


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace("k_s: 7400.0", "k_s: " + "9" * 400), "k_s': an integer of 1329 bits"),
        (lambda t: t.replace("k_s: 7400.0", "k_s: " + "9" * 5000), "not valid YAML"),
        (lambda t: t + "\n1: 2\n", "parameter names must be text"),
        (lambda t: t + "\n[1, 2]: 3\n", "not valid YAML"),
        (lambda t: t.replace("k_s: 7400.0", "k_s: 7400.0\n    k_s: 7000.0"), "given twice"),
    ],
)
def test_hostile_files_give_a_clear_error(tmp_path, edit, match):
    text = (config_dir() / "double_spring.yaml").read_text()
    f = tmp_path / "p.yaml"
    f.write_text(edit(text))
    with pytest.raises(ParameterError, match=match):
        load_params(f)


def test_binary_file_and_yaml_1_2_numbers(tmp_path):
    f = tmp_path / "bin.yaml"
    f.write_bytes(b"\xff\xfe\x00k_s: 1\n\x80\x81")
    with pytest.raises(ParameterError, match="not a text file"):
        load_params(f)
    text = (config_dir() / "double_spring.yaml").read_text().replace("k_s: 7400.0", "k_s: 7e3")
    f.write_text(text)
    assert load_params(f).k_s == 7000.0  # YAML 1.2 reads 7e3 as a number


def test_a_ros_parameter_file_form_loads_the_same_set(tmp_path):
    """The shipped files are ROS 2 parameter files (``/**: ros__parameters:``); a flat file and
    one addressed to a node hold the same set, node parameters beside the fields left out."""
    flat = tmp_path / "flat.yaml"
    flat.write_text(yaml.safe_dump(_base()))
    node = tmp_path / "node.yaml"
    node.write_text(
        yaml.safe_dump({"hopper_sim": {"ros__parameters": {**_base(), "mode": "lockstep"}}})
    )
    shipped = default_params("double")
    assert load_params(flat).as_dict() == load_params(node).as_dict() == shipped.as_dict()
    top = yaml.safe_load((config_dir() / "double_spring.yaml").read_text())
    assert list(top) == ["/**"] and "ros__parameters" in top["/**"]


def test_a_saved_set_loads_back_as_itself(tmp_path):
    from hopper_description.parameters import save_params

    p = default_params("double").replace(c_b=2.25, k_s=6660.0)
    path = save_params(p, tmp_path / "robot.yaml", comment="a robot\nwith two lines")
    assert path.read_text().startswith("# a robot\n# with two lines\n/**:")
    assert load_params(path) == p


def test_the_robot_as_built_is_the_model_with_its_dampings_and_series_spring_off():
    """double_spring_as_built.yaml (the README's mismatched robot) is double_spring.yaml with
    every damping ×1.5 and k_s ×0.9, nothing else."""
    model = load_params(config_dir() / "double_spring.yaml")
    built = load_params(config_dir() / "double_spring_as_built.yaml")
    off = {"c_b": 1.5, "c_p": 1.5, "c_s": 1.5, "k_s": 0.9}
    expected = model.replace(**{k: f * getattr(model, k) for k, f in off.items()}).as_dict()
    assert built.as_dict() == pytest.approx(expected)
