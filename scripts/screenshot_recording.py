"""Screenshot of a Rerun recording as the native viewer draws it, on a machine without a screen.

Starts a virtual X server (Xvfb) on a free display, opens the recording in Rerun's native
viewer with Mesa's software Vulkan driver and lets the viewer write its own screenshot
(``--screenshot-to``; an X-level capture gives a black image). Every process it starts is
ended by its id, also on errors, timeouts and Ctrl-C: the viewer runs in its own process group
(the ``rerun`` console script is a Python wrapper around the viewer binary; ending the wrapper
alone would leave the viewer running) and Xvfb is ended by its PID.

Usage::

    python scripts/screenshot_recording.py RUN.rrd OUT.png
    python scripts/screenshot_recording.py RUN.rrd OUT.png --window-size 1200x800 --timeout 600

Needs (Debian): ``xvfb mesa-vulkan-drivers libvulkan1 libgl1-mesa-dri libegl1
libxkbcommon-x11-0 libx11-6``. The PNG has twice the window size (the viewer's pixel ratio
under Xvfb; 3200x2000 for the default 1600x1000). The X pointer is
parked outside the window (no hover tooltip in the picture). The viewer is started with
``--new`` (its own port; never handing the file to a viewer that already runs) and a fresh
state folder, so the picture shows the recording's own default blueprint.

Exit codes: 0 written; 2 bad arguments; 3 a tool is missing (Xvfb, the ``rerun`` CLI);
4 the viewer failed or timed out (nothing is written under OUT.png).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXIT_USAGE, EXIT_MISSING, EXIT_FAILED = 2, 3, 4
#: How long Xvfb may take to report its display number. [s] It takes ~0.1 s; a loaded
#: 2-core machine can be 50x slower.
XVFB_START_TIMEOUT = 10.0
#: Physical pixels per point of the viewer under Xvfb (measured; WINIT_X11_SCALE_FACTOR=1 does
#: not change it).
PIXEL_RATIO = 2
#: How long a process may take to exit after SIGTERM before it gets SIGKILL. [s]
TERM_GRACE = 5.0


class ScreenshotError(Exception):
    """A failure with its exit code; the message is the one line printed."""

    def __init__(self, message: str, code: int = EXIT_FAILED):
        super().__init__(message)
        self.code = code


def find_rerun() -> Path:
    """The ``rerun`` CLI of this interpreter's environment (next to sys.executable), or PATH's."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file() and os.access(beside, os.X_OK):
        return beside
    found = shutil.which("rerun")
    if found is None:
        raise ScreenshotError("the rerun CLI must be installed (pip install rerun-sdk); got "
                              f"none next to {sys.executable} or on PATH", EXIT_MISSING)
    return Path(found)


def _stop(proc: subprocess.Popen, *, group: bool) -> None:
    """End ``proc`` (and its process group if ``group``): SIGTERM, then SIGKILL after a grace."""
    def send(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if group:
                os.killpg(proc.pid, sig)  # the group id is the leader's pid (start_new_session)
            else:
                proc.send_signal(sig)

    if proc.poll() is None or group:
        send(signal.SIGTERM)
        try:
            proc.wait(timeout=TERM_GRACE)
        except subprocess.TimeoutExpired:
            send(signal.SIGKILL)
            proc.wait()
        if group:
            # the viewer binary may outlive its wrapper (the group leader) by a moment
            deadline = time.monotonic() + TERM_GRACE
            while _group_alive(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            send(signal.SIGKILL)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a foreign group took the id
        return False
    return True


def _park_pointer(display: int, x: int, y: int) -> bool:
    """Move the X pointer of ``display`` to (x, y) [px] (libX11's XWarpPointer); True if done.

    The pointer starts at the screen's centre, over the viewer, which then draws a hover
    tooltip into the screenshot; parked outside the window it touches nothing.
    """
    name = ctypes.util.find_library("X11") or "libX11.so.6"
    try:
        x11 = ctypes.CDLL(name)
    except OSError:
        return False
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XWarpPointer.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_int,
                                 ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_int]
    x11.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = x11.XOpenDisplay(f":{display}".encode())
    if not dpy:
        return False
    try:
        x11.XWarpPointer(dpy, 0, x11.XDefaultRootWindow(dpy), 0, 0, 0, 0, x, y)
        x11.XSync(dpy, 0)
    finally:
        x11.XCloseDisplay(dpy)
    return True


def _start_xvfb(width: int, height: int) -> tuple[subprocess.Popen, int]:
    """Start Xvfb on the first free display (``-displayfd``); return it and the display."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise ScreenshotError("Xvfb must be installed (apt-get install xvfb); got none on PATH",
                              EXIT_MISSING)
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(
            [xvfb, "-displayfd", str(write_fd), "-screen", "0", f"{width}x{height}x24",
             "-nolisten", "tcp", "-noreset"],  # no reset (pointer re-centred) between clients
            pass_fds=(write_fd,), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, start_new_session=True)
    finally:
        os.close(write_fd)
    try:
        text = b""
        deadline = time.monotonic() + XVFB_START_TIMEOUT
        while not text.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([read_fd], [], [], left)[0]:
                raise ScreenshotError(f"Xvfb must report its display within "
                                      f"{XVFB_START_TIMEOUT:g} s; got nothing")
            part = os.read(read_fd, 64)
            if not part:
                err = proc.stderr.read().decode(errors="replace").strip().splitlines()
                raise ScreenshotError(f"Xvfb must start; got exit {proc.wait()}"
                                      + (f" ({err[-1]})" if err else ""))
            text += part
    except BaseException:
        _stop(proc, group=False)
        raise
    finally:
        os.close(read_fd)
    return proc, int(text.strip())


def screenshot(rrd: Path, out: Path, *, window_size: tuple[int, int] = (1600, 1000),
               timeout: float = 300.0) -> float:
    """Write the viewer's screenshot of ``rrd`` to ``out`` (atomically); return its time [s].

    Raises
    ------
    ScreenshotError
        A tool is missing, Xvfb or the viewer failed, or the viewer took over ``timeout``.
    """
    rerun = find_rerun()
    width, height = window_size
    out.parent.mkdir(parents=True, exist_ok=True)
    xvfb = viewer = None
    with tempfile.TemporaryDirectory(prefix="twin-screenshot-") as state:
        fd, part = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".png", dir=out.parent)
        os.close(fd)
        part = Path(part)
        try:
            # The window sits at (0, 0), PIXEL_RATIO physical pixels a point; the screen is
            # larger, so that the pointer can be parked outside the window.
            screen_w, screen_h = PIXEL_RATIO * width + 64, PIXEL_RATIO * height + 64
            xvfb, display = _start_xvfb(screen_w, screen_h)
            _park_pointer(display, screen_w - 1, screen_h - 1)
            runtime = Path(state) / "runtime"
            runtime.mkdir(mode=0o700)
            env = {**os.environ, "DISPLAY": f":{display}", "XDG_RUNTIME_DIR": str(runtime),
                   "XDG_DATA_HOME": str(Path(state) / "data")}  # no persisted viewer state
            env.pop("WAYLAND_DISPLAY", None)
            start = time.monotonic()
            viewer = subprocess.Popen(
                [str(rerun), "--renderer", "vulkan", "--window-size", f"{width}x{height}",
                 "--new", "--bind", "127.0.0.1", "--screenshot-to", str(part), str(rrd)],
                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, start_new_session=True)
            try:
                log, _ = viewer.communicate(timeout=timeout)
            except subprocess.TimeoutExpired as e:
                raise ScreenshotError(f"the viewer must write the screenshot within "
                                      f"{timeout:g} s; got none (--timeout)") from e
            elapsed = time.monotonic() - start
            if viewer.returncode != 0 or part.stat().st_size == 0:
                lines = log.decode(errors="replace").strip().splitlines()
                raise ScreenshotError(f"the viewer must exit 0 with a screenshot; got exit "
                                      f"{viewer.returncode}" + (f": {lines[-1]}" if lines else ""))
            os.chmod(part, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
            os.replace(part, out)
            return elapsed
        finally:
            if viewer is not None:
                _stop(viewer, group=True)
            if xvfb is not None:
                _stop(xvfb, group=False)
            with contextlib.suppress(FileNotFoundError):
                part.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"(\d+)x(\d+)", text)
    if not m or min(int(m[1]), int(m[2])) < 100:
        raise argparse.ArgumentTypeError(
            f"window size must be WIDTHxHEIGHT, each >= 100 [px]; got {text!r}")
    return int(m[1]), int(m[2])


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"timeout must be a positive number [s]; got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rrd", type=Path, help="the .rrd recording")
    parser.add_argument("out", type=Path, help="the PNG to write")
    parser.add_argument("--window-size", type=_size, default=(1600, 1000),
                        help="viewer window WIDTHxHEIGHT [px] (default 1600x1000)")
    parser.add_argument("--timeout", type=_positive, default=300.0,
                        help="give up after this long [s] (default 300; 7 s on an idle "
                             "2-core machine, minutes on a loaded one)")
    args = parser.parse_args(argv)
    if not args.rrd.is_file():
        print(f"error: recording must be an existing file; got {str(args.rrd)!r}",
              file=sys.stderr)
        return EXIT_USAGE
    if args.out.suffix.lower() != ".png":
        print(f"error: output must end in .png; got {str(args.out)!r}", file=sys.stderr)
        return EXIT_USAGE

    def terminate(signum, frame):
        raise KeyboardInterrupt  # so that the finally blocks end what was started

    signal.signal(signal.SIGTERM, terminate)
    try:
        elapsed = screenshot(args.rrd, args.out, window_size=args.window_size,
                             timeout=args.timeout)
    except ScreenshotError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    print(f"{args.out} written ({elapsed:.1f} s in the viewer)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
