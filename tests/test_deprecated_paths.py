"""Old import paths (before the layered layout) work for one release: they warn and re-export."""

from __future__ import annotations

import importlib
import re
import sys
import warnings

import pytest

#: Old path -> the new modules its public names now come from.
MOVED = {
    "twin.params": ["twin.config"],
    "twin.model": ["twin.plant.model"],
    "twin.disturbance": ["twin.plant.disturbance"],
    "twin.engines": ["twin.plant.engines"],
    "twin.engines.reference": ["twin.plant.engines.reference"],
    "twin.engines.mujoco": ["twin.plant.engines.mujoco"],
    "twin.engines.native": ["twin.plant.engines.native"],
    "twin.gains": ["twin.control.gains"],
    "twin.observer": ["twin.control.observer"],
    "twin.controller": ["twin.control.controller"],
    "twin.baselines": ["twin.control.baselines"],
    "twin.synthesis": ["twin.control.synthesis", "twin.control.synthesis.problem",
                       "twin.control.synthesis.analysis", "twin.control.synthesis.lmi",
                       "twin.control.synthesis.verification"],
    "twin.simulate": ["twin.sim.simulate", "twin.sim.trajectory"],
    "twin.fast": ["twin.sim.fast"],
    "twin.kernels": ["twin.sim.kernels"],
    "twin.metrics": ["twin.sim.metrics"],
    "twin.plotting": ["twin.io.figures"],
    "twin.progress": ["twin.io.progress"],
    "twin.recording": ["twin.io.recording"],
    "twin.sidecar": ["twin.io.sidecar"],
    "twin.crosscheck": ["twin.studies.crosscheck"],
    "twin.reproduce": ["twin.studies.reproduce"],
    "twin.campaign": ["twin.studies.campaign"],
    "twin.bench": ["twin.studies.bench"],
}
#: Names every user of the documented API relies on (a shim losing one must fail here).
DOCUMENTED = {
    "twin.params": {"load_scenario", "PlantParams", "Scenario", "paper_exogenous"},
    "twin.simulate": {"simulate", "Trajectory"},
    "twin.synthesis": {"synthesize", "analyse", "verify", "gain_report"},
    "twin.campaign": {"load_campaign", "run_campaign", "expand", "COLUMN_NAMES"},
}


@pytest.fixture
def fresh(monkeypatch):
    """Import a module anew (its shim runs again); sys.modules is restored afterwards."""
    def load(name: str):
        parent = name.rpartition(".")[0]
        if parent in MOVED:  # the parent shim's own warning is tested on its own
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                importlib.import_module(parent)
        if name in sys.modules:
            monkeypatch.delitem(sys.modules, name)
        return importlib.import_module(name)
    yield load
    for name in MOVED:  # shims imported by the test are dropped again
        sys.modules.pop(name, None)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_warns_and_gives_the_same_objects(old, fresh):
    if old in ("twin.kernels",):
        pytest.importorskip("numba", reason="twin.kernels needs numba (twin[fast])")
    new = [importlib.import_module(m) for m in MOVED[old]]
    with pytest.warns(DeprecationWarning, match=re.escape(old) + ".*" + re.escape(MOVED[old][0])):
        shim = fresh(old)
    assert shim.__all__, f"{old} re-exports nothing"
    assert DOCUMENTED.get(old, set()) <= set(shim.__all__)
    for name in shim.__all__:
        obj = getattr(shim, name)
        assert any(getattr(m, name, None) is obj for m in new), (
            f"{old}.{name} is not the object of {', '.join(MOVED[old])}")


def test_new_paths_do_not_warn():
    """The package itself never goes through an old path (filterwarnings = error proves it
    for the suite; this pins it for a clean interpreter too)."""
    import subprocess

    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning); "
            "import twin.cli, twin.studies.campaign, twin.studies.reproduce, twin.sim.simulate, "
            "twin.control.synthesis, twin.plant.engines.mujoco, twin.io.sidecar; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"
