"""Headless-browser screenshots of the documentation site: the home page and the reproduction
report, as a person sees them.

Builds the site with ``mkdocs build --strict`` into a temporary folder (or uses ``--site DIR``,
an already built one) and lets headless Chromium write each screenshot
(``--headless --screenshot``). The browser runs in its own process group with a fresh profile
folder and is ended by its id on timeouts and Ctrl-C.

Usage::

    python scripts/screenshot_docs.py OUT_DIR            # writes OUT_DIR/home.png, reproduction.png
    python scripts/screenshot_docs.py OUT_DIR --site site --window-size 1280x900

Needs the extra ``twin[docs]`` and a Chromium (Debian: ``apt-get install chromium``); the
report's verdict marks (✅ ❌ ➖) need a colour-emoji font (``fonts-noto-color-emoji``), or they
show as empty boxes. The shots in ``docs/images/site-*.png`` were taken with both.

Exit codes: 0 written; 2 bad arguments; 3 a tool is missing (mkdocs, chromium); 4 the build
or the browser failed or timed out (nothing is written under the final names).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twin.io.files import atomic_path  # noqa: E402

#: Pages to take, by output name: path inside the built site.
PAGES = {"home": "index.html", "reproduction": "reproduction/report/index.html"}
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_browser() -> str | None:
    """The first Chromium-like browser on PATH, or None."""
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


def _run(cmd: list[str], timeout: float, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)  # the browser and its helper processes
        proc.wait()
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def screenshot(browser: str, page: Path, out: Path, size: tuple[int, int],
               timeout: float) -> None:
    """Write ``out`` (PNG) of the local ``page`` at ``size`` (width, height) pixels."""
    with tempfile.TemporaryDirectory(prefix="twin-browser-") as profile, atomic_path(out) as tmp:
        png = Path(profile) / "shot.png"
        run = _run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                    "--hide-scrollbars", f"--user-data-dir={profile}",
                    f"--window-size={size[0]},{size[1]}", f"--screenshot={png}",
                    page.as_uri()], timeout)
        if run.returncode != 0 or not png.is_file() or png.stat().st_size == 0:
            raise RuntimeError(f"chromium failed on {page} (exit {run.returncode}): "
                               f"{run.stderr.strip()[-300:]}")
        shutil.copyfile(png, tmp)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="folder for the PNG files")
    parser.add_argument("--site", help="an already built site folder (default: build one)")
    parser.add_argument("--window-size", default="1280x900", help="WIDTHxHEIGHT [1280x900]")
    parser.add_argument("--timeout", type=float, default=300.0, help="per step [s] [300]")
    args = parser.parse_args(argv)
    m = re.fullmatch(r"(\d+)x(\d+)", args.window_size)
    if not m:
        print(f"screenshot_docs: --window-size must be WIDTHxHEIGHT; got {args.window_size!r}",
              file=sys.stderr)
        return 2
    size = (int(m.group(1)), int(m.group(2)))
    browser = find_browser()
    if browser is None:
        print("screenshot_docs: a Chromium must be installed (apt-get install chromium); got "
              f"none of {', '.join(BROWSERS)} on PATH", file=sys.stderr)
        return 3
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="twin-site-") as built:
        site = (Path(args.site) if args.site else Path(built)).resolve()
        try:
            if not args.site:
                run = _run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                            str(site)], args.timeout, cwd=ROOT)
                if run.returncode != 0:
                    print(f"screenshot_docs: mkdocs build --strict failed: "
                          f"{run.stderr.strip()[-500:]}", file=sys.stderr)
                    return 4
            for name, rel in PAGES.items():
                page = site / rel
                if not page.is_file():
                    print(f"screenshot_docs: the site must have {rel}; got none in {site}",
                          file=sys.stderr)
                    return 4
                screenshot(browser, page, out / f"{name}.png", size, args.timeout)
                print(f"wrote {out / f'{name}.png'}")
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            print(f"screenshot_docs: {e}", file=sys.stderr)
            return 4
    return 0


if __name__ == "__main__":
    sys.exit(main())
