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


# Third-party imports -> the rosdep key that provides them (rosdistro's rosdep/python.yaml).
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "yaml": "python3-yaml",
    "numba": "python3-numba",  # brings llvmlite
    "llvmlite": "python3-numba",
    "casadi": "casadi-pip",
    "rosbags": "python3-rosbags-pip",
    "mcap_ros2": "mcap-ros2-support",
    "hypothesis": "python3-hypothesis",
    "pytest": "python3-pytest",
    "websockets": "python3-websockets",
    "catkin_pkg": "python3-catkin-pkg",
}
# Imports without a rosdep key: pinned in requirements.lock and named in the package.xml's
# comment "pip only (no rosdep key): ..." (a key that does not exist breaks rosdep install).
PIP_ONLY = {
    "dask": "dask",
    "distributed": "distributed",
    "foxglove": "foxglove-sdk",
    "mcap": "mcap",
}


def third_party_imports(folder: Path) -> set[str]:
    """Top-level names imported by the Python files under ``folder`` that are neither the
    standard library nor hopper packages, nor relative."""
    import ast
    import sys

    names = set()
    for f in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    own = {f.stem for f in folder.glob("*.py")}  # a test module imports its siblings
    return {
        n
        for n in names - own
        if n not in sys.stdlib_module_names and not n.startswith("hopper_") and n != "__future__"
    }


def ros_packages() -> set[str]:
    from ament_index_python.packages import get_packages_with_prefixes

    return set(get_packages_with_prefixes())


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_every_third_party_import_is_declared_in_package_xml(name):
    """Each import of a package's modules is an exec_depend (its tests' imports a
    test_depend): a ROS package by its name, a Python package by its rosdep key, or, with no
    rosdep key, named in the manifest's pip-only comment and pinned in requirements.lock."""
    import re

    manifest = ROOT / "src" / name / "package.xml"
    pkg = parse_package(manifest)
    exec_deps = {d.name for d in pkg.exec_depends} | {d.name for d in pkg.build_export_depends}
    test_deps = exec_deps | {d.name for d in pkg.test_depends}
    comment = re.search(r"pip only \(no rosdep key\): (.*?) \(requirements", manifest.read_text())
    pip_only = {s.strip() for s in comment.group(1).split(",")} if comment else set()
    lock = (ROOT / "requirements.lock").read_text().lower()
    ros = ros_packages()
    for folder, deps in ((name, exec_deps), ("test", test_deps)):
        missing = []
        for imp in sorted(third_party_imports(ROOT / "src" / name / folder)):
            if imp in ros:
                key = imp
            elif imp in ROSDEP_KEYS:
                key = ROSDEP_KEYS[imp]
            elif imp in PIP_ONLY:
                dist = PIP_ONLY[imp]
                assert f"\n{dist}==" in "\n" + lock, f"{dist} is not pinned in requirements.lock"
                if dist not in pip_only:
                    missing.append(f"{imp} (pip only: name {dist} in the manifest's comment)")
                continue
            else:
                missing.append(f"{imp} (no rosdep key known: add it to ROSDEP_KEYS or PIP_ONLY)")
                continue
            if key not in deps:
                missing.append(f"{imp} ({key})")
        assert not missing, f"{name}/{folder}: undeclared imports {missing}"
