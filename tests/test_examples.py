"""Every script in examples/ runs (the docs site's gallery) and writes what it promises."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
#: Extras an example needs: module -> reason to skip without it.
NEEDS = {
    "bode_and_margins.py": "control",
    "gym_residual_policy.py": "gymnasium",
    "fmu_cosimulation.py": "fmpy",
}


def test_the_gallery_lists_every_example():
    gallery = (ROOT / "docs" / "gallery.md").read_text(encoding="utf-8")
    assert len(EXAMPLES) >= 4
    for path in EXAMPLES:
        assert f'--8<-- "{path.relative_to(ROOT).as_posix()}"' in gallery, path.name


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_and_writes_its_output(path, tmp_path):
    need = NEEDS.get(path.name)
    if need and importlib.util.find_spec(need) is None:
        pytest.skip(f"{need} (an optional extra) is not installed")
    run = subprocess.run([sys.executable, str(path), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    wrote = [line.split(" ", 1)[1] for line in run.stdout.splitlines()
             if line.startswith("wrote ")]
    assert wrote, run.stdout
    for name in wrote:
        assert Path(name).stat().st_size > 0
