"""The documentation site builds with ``mkdocs build --strict`` (broken links fail it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs", reason="mkdocs (extra twin[docs]) missing")
pytest.importorskip("material", reason="mkdocs-material (extra twin[docs]) missing")
pytest.importorskip("mkdocstrings", reason="mkdocstrings (extra twin[docs]) missing")

ROOT = Path(__file__).resolve().parents[1]


def _build(config: Path, site: Path, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(config),
         "--site-dir", str(site)],
        capture_output=True, text=True, timeout=600, cwd=cwd,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin"})


def test_the_site_builds_strict_with_every_page(tmp_path):
    site = tmp_path / "site"
    run = _build(ROOT / "mkdocs.yml", site, ROOT)
    assert run.returncode == 0, run.stderr[-3000:]
    for page in ("index.html", "getting-started/index.html", "physics/index.html",
                 "scenario-schema/index.html", "reproduction/report/index.html",
                 "campaigns/robustness-summary/index.html", "gallery/index.html",
                 "interfaces/index.html", "api/interfaces/index.html"):
        assert (site / page).stat().st_size > 0, page
    gallery = (site / "gallery" / "index.html").read_text(encoding="utf-8")
    assert "load_checked_gains" in gallery  # the example scripts are included, not linked
    api = (site / "api" / "interfaces" / "index.html").read_text(encoding="utf-8")
    assert "loop_margins" in api  # rendered from the docstrings
    interfaces = (site / "interfaces" / "index.html").read_text(encoding="utf-8")
    assert "dobc_policy" in interfaces  # the README section, included


def test_a_broken_link_fails_the_strict_build(tmp_path):
    """Negative control: the strict build does reject what the site must not contain."""
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text("# Home\n\nSee [the missing page](missing.md).\n")
    config = tmp_path / "mkdocs.yml"
    config.write_text("site_name: t\ndocs_dir: docs\ntheme:\n  name: material\n")
    run = _build(config, tmp_path / "site", tmp_path)
    assert run.returncode != 0
    assert "missing.md" in run.stderr
