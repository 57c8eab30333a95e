"""One linter and formatter for the whole tree: ruff check and ruff format --check."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def repo_root() -> Path:
    for parent in Path(__file__).resolve().parents:
        if (parent / "ruff.toml").exists():
            return parent
    pytest.skip("not run from a source checkout (no ruff.toml above this file)")


def ruff() -> list[str]:
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    return [exe]


def test_ruff_check_whole_tree():
    root = repo_root()
    r = subprocess.run([*ruff(), "check", "--no-cache", str(root)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_ruff_format_whole_tree():
    root = repo_root()
    r = subprocess.run(
        [*ruff(), "format", "--check", "--no-cache", str(root)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stdout + r.stderr
