"""The packages are valid ROS 2 packages and install their executables the ROS way."""

import configparser
import os
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = [
    "hopper_description",
    "hopper_ros",
    "hopper_sim",
    "hopper_hardware",
    "hopper_control",
    "hopper_planning",
    "hopper_msgs",
    "hopper_bringup",
]
PYTHON_PACKAGES = [p for p in PACKAGES if p != "hopper_msgs"]


@pytest.mark.parametrize("name", PACKAGES)
def test_package_xml_is_valid_format_3(name):
    pkg = parse_package(ROOT / "src" / name / "package.xml")  # raises on invalid manifests
    pkg.validate()
    assert pkg.package_format == 3
    assert pkg.name == name
    build_type = pkg.get_build_type()
    assert build_type == ("ament_cmake" if name == "hopper_msgs" else "ament_python")


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_executables_install_into_lib_package(name):
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "src" / name / "setup.cfg")
    assert cfg["install"]["install_scripts"] == f"$base/lib/{name}"
    assert cfg["develop"]["script_dir"] == f"$base/lib/{name}"
    lib = ROOT / "install" / name / "lib" / name
    for exe in lib.iterdir() if lib.exists() else []:
        assert os.access(exe, os.X_OK), exe


def test_every_executable_path_in_the_docs_and_scripts_exists():
    """The README, the docs and the scripts name executables by their installed path."""
    import re

    texts = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "scripts").glob("*.sh")]
    pattern = re.compile(r"install/(hopper_\w+)/lib/(hopper_\w+)/(\w+)")
    seen = set()
    for path in texts:
        for m in pattern.finditer(path.read_text()):
            pkg, lib, _exe = m.groups()
            assert pkg == lib, f"{path.name}: {m.group(0)} (package and lib folder differ)"
            seen.add(m.group(0))
    assert seen
    missing = [p for p in sorted(seen) if not (ROOT / p).exists()]
    assert not missing, missing
