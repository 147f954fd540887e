"""Each Python snippet of the README's interfaces section runs as it is."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
SECTION = README.split("[start:interfaces]", 1)[-1].split("[end:interfaces]", 1)[0]
SNIPPETS = re.findall(r"```python\n(.*?)```", SECTION, flags=re.DOTALL)
#: The optional extra each snippet needs, found by the module it imports.
EXTRAS = {"twin.linear": "control", "gymnasium": "gymnasium", "fmpy": "fmpy"}


def test_the_section_has_one_snippet_per_interface():
    assert "[end:interfaces]" in README
    assert len(SNIPPETS) == 3


@pytest.mark.parametrize("code", SNIPPETS, ids=["control", "gym", "fmi"])
def test_readme_snippet_runs(code, tmp_path):
    for module, extra in EXTRAS.items():
        if re.search(rf"^(?:from|import) {re.escape(module)}\b", code, flags=re.MULTILINE) \
                and importlib.util.find_spec(extra) is None:
            pytest.skip(f"{extra} (an optional extra) is not installed")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip()  # each snippet prints its result
