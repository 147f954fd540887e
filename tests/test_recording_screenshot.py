"""The recording as the native Rerun viewer draws it: a screenshot under Xvfb, checked by region.

``scripts/screenshot_recording.py`` starts Xvfb and the viewer (Mesa's software Vulkan) and
lets the viewer write its own PNG. The regions checked follow from the default blueprint of
:mod:`twin.io.viewer`: three equal columns; the left one holds the 3-D joint above the states,
the middle one the output group (60 % of the height) above the disturbance group.
"""

from __future__ import annotations

import ctypes.util
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from helpers import console_script, with_sim

import twin
from twin.config import load_scenario
from twin.io.recording import save_trajectory
from twin.sim.simulate import simulate

REPO = Path(twin.__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "screenshot_recording.py"
_VULKAN_ICDS = [Path(d) / "icd.d" for d in ("/usr/share/vulkan", "/etc/vulkan")]


def _missing() -> str | None:
    if not sys.platform.startswith("linux"):
        return "the screenshot recipe is for Linux (Xvfb)"
    if shutil.which("Xvfb") is None:
        return "Xvfb is not installed (apt-get install xvfb)"
    if ctypes.util.find_library("vulkan") is None:
        return "the Vulkan loader is not installed (apt-get install libvulkan1)"
    if not any(d.is_dir() and any(d.glob("lvp_icd*.json")) for d in _VULKAN_ICDS):
        return ("Mesa's software Vulkan driver is not installed "
                "(apt-get install mesa-vulkan-drivers)")
    if console_script("rerun") is None:
        return "the rerun CLI of rerun-sdk is not installed"
    return None


needs_viewer = pytest.mark.skipif(_missing() is not None, reason=str(_missing()))
PIL = pytest.importorskip("PIL.Image", reason="reading PNGs needs Pillow (a matplotlib dependency)")

#: y_d's colour in the recording (twin.io.recording) and the viewer's dark background.
Y_D = np.array([240, 228, 66])
BACKGROUND = np.array([13, 13, 13])
#: A pixel "has" a colour within this L1 distance: anti-aliasing blends a 1.5-point line with
#: the background at its edges; its core keeps the colour to a few units.
NEAR = 60
#: How long the viewer may take. [s] ~7 s on an idle 2-core machine, 2 minutes measured with six
#: other jobs running; generous so that a loaded CI machine does not fail the test.
TIMEOUT = 600


def _survivors(marker: str) -> list[int]:
    """PIDs of processes whose environment holds ``marker`` (what the script started)."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and int(proc.name) != os.getpid():
            try:
                if marker.encode() in (proc / "environ").read_bytes():
                    found.append(int(proc.name))
            except OSError:  # gone, or not ours
                continue
    return found


def _run_script(rrd: Path, out: Path, *extra: str) -> tuple[subprocess.CompletedProcess, str]:
    marker = f"TWIN_SCREENSHOT_TEST={uuid.uuid4().hex}"
    key, value = marker.split("=")
    proc = subprocess.run([sys.executable, str(SCRIPT), str(rrd), str(out), *extra],
                          env={**os.environ, key: value}, capture_output=True, text=True,
                          timeout=TIMEOUT + 60)
    return proc, marker


@pytest.fixture(scope="module")
def rrd(tmp_path_factory) -> Path:
    """A 2 s run of the default scenario (paper-ah, its default gains), recorded."""
    traj = simulate(with_sim(load_scenario("paper-ah"), duration=2.0))
    return save_trajectory(traj, tmp_path_factory.mktemp("shot") / "run.rrd")


@pytest.mark.slow
@needs_viewer
def test_screenshot_shows_the_joint_and_y_d_and_leaves_no_process(rrd, tmp_path):
    out = tmp_path / "shot.png"
    proc, marker = _run_script(rrd, out, "--timeout", str(TIMEOUT))
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout.strip())  # the viewer's time, for the record
    assert _survivors(marker) == []
    img = np.asarray(PIL.open(out).convert("RGB")).astype(int)
    height, width, _ = img.shape
    assert (width, height) == (3200, 2000)  # 1600x1000 points at the viewer's pixel ratio 2

    # Not blank: far from one colour.
    background = np.abs(img - BACKGROUND).sum(axis=-1) <= 6
    assert 0.05 < 1.0 - background.mean() < 0.9

    def region(x0, x1, y0, y1):
        return img[int(y0 * height):int(y1 * height), int(x0 * width):int(x1 * width)]

    def has(part, colour) -> int:
        return int(np.sum(np.abs(part - colour).sum(axis=-1) <= NEAR))

    # The 3-D view (left column, upper half, inside its frame) is not uniform: the joint is in
    # it, shaded, with hundreds of distinct colours.
    joint = region(0.02, 0.31, 0.08, 0.45)
    assert len(np.unique(joint.reshape(-1, 3), axis=0)) > 200
    assert np.mean(np.abs(joint - BACKGROUND).sum(axis=-1) > 30) > 0.02
    # The rotor's orange is drawn (shaded: a wide tolerance on a bright, saturated orange).
    assert has(joint, [255, 127, 14]) > 500

    # y_d's yellow is in the output group (middle column, top 60 %): a 1.5-point line across
    # the panel is ~3 px by ~900 px ...
    output = region(0.34, 0.66, 0.04, 0.6)
    assert has(output, Y_D) > 1000
    # ... and nowhere in the states group (left column, lower half): the check can fail.
    states = region(0.0, 0.33, 0.55, 0.95)
    assert has(states, Y_D) == 0


@pytest.mark.slow
@needs_viewer
def test_timeout_ends_every_process_and_writes_nothing(rrd, tmp_path):
    out = tmp_path / "shot.png"
    # 3 s: the wrapper has started the viewer binary (it takes ~0.5 s), which is not done
    # (it needs ~7 s on an idle machine).
    proc, marker = _run_script(rrd, out, "--timeout", "3")
    assert proc.returncode == 4, proc.stderr
    assert "within 3 s" in proc.stderr
    assert _survivors(marker) == []
    assert list(tmp_path.iterdir()) == []  # no PNG, no partial file


def test_bad_arguments_are_one_line_and_exit_2(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"not read: the arguments are checked first")
    for args, match in (([str(tmp_path / "none.rrd"), str(tmp_path / "a.png")], "existing file"),
                        ([str(rrd), str(tmp_path / "a.jpg")], "end in .png")):
        proc = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2
        assert match in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "a.png").exists()
