"""The handbook and the front page: the strict site build, the front page's links, the wire
protocol version the documents name, the changelog's form."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MKDOCS = ROOT / ".venv/bin/mkdocs"
LINK = re.compile(r"\]\(([^)\s]+)\)")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The handbook built strictly (a broken link, a missing anchor or a page left out of the
    navigation fails the build)."""
    out = tmp_path_factory.mktemp("site")
    r = subprocess.run(
        [str(MKDOCS), "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out


def test_the_handbook_builds_strictly(site):
    assert (site / "index.html").exists()
    for page in (ROOT / "docs").glob("*.md"):
        built = site / ("index.html" if page.stem == "index" else f"{page.stem}/index.html")
        assert built.exists(), page.name


def test_every_link_of_the_front_page_reaches_its_page_and_anchor(site):
    """The README is read on the forge, outside the site: its links to the handbook are
    checked here against the built pages' anchors."""
    text = (ROOT / "README.md").read_text()
    links = [m.group(1) for m in LINK.finditer(text)]
    assert any(link.startswith("docs/") for link in links)
    for link in links:
        if link.startswith(("http://", "https://")):
            continue
        path, _, anchor = link.partition("#")
        assert (ROOT / path).exists(), link
        if anchor:
            assert path.startswith("docs/") and path.endswith(".md"), link
            stem = Path(path).stem
            html = (site / ("index.html" if stem == "index" else f"{stem}/index.html")).read_text()
            assert f'id="{anchor}"' in html, link


def test_the_front_page_is_short_and_says_how_to_change_the_main_pieces():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 160
    for what in ("control law", "contact model", "wire protocol", "run the robot"):
        assert what in text, what


def test_the_documents_name_only_the_wire_protocol_version_spoken():
    from hopper_hardware.wire import VERSION

    texts = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    named = re.compile(
        r"(?:wire|protocol|link)[ -](?:protocol[ ,]*)?(?:version |v)(\d+)", re.IGNORECASE
    )
    for path in texts:
        for m in named.finditer(path.read_text()):
            assert int(m.group(1)) == VERSION, (path.name, m.group(0))
    assert f"version {VERSION}" in (ROOT / "docs/wire_protocol.md").read_text()


def test_the_changelog_keeps_a_changelog():
    """Releases newest first as ``## [x.y.z] - YYYY-MM-DD``, each change under one of Keep a
    Changelog's kinds."""
    kinds = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
    versions = []
    for line in (ROOT / "CHANGELOG.md").read_text().splitlines():
        if line.startswith("## "):
            m = re.fullmatch(r"## \[(\d+)\.(\d+)\.(\d+)\] - \d{4}-\d\d-\d\d", line)
            assert m, line
            versions.append(tuple(int(g) for g in m.groups()))
        elif line.startswith("### "):
            assert line[4:] in kinds, line
    assert versions and versions == sorted(versions, reverse=True)
