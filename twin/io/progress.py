"""Progress reporting on stderr: a bar on a terminal, periodic lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Callable progress reporter ``progress(fraction)``.

    On a terminal it redraws a one-line bar at most every 0.2 s; elsewhere (CI logs, pipes)
    it prints a line every 10 %. ``quiet=True`` silences it.
    """

    def __init__(self, label: str, *, stream: TextIO | None = None, quiet: bool = False):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self._last_draw = 0.0
        self._last_decile = -1

    def note(self, text: str) -> None:
        """Print one line ``<label>: <text>`` now (e.g. before a long compile)."""
        if self.quiet:
            return
        self.stream.write(f"{'' if not self.tty else chr(13)}{self.label}: {text}\n")
        self.stream.flush()

    def __call__(self, fraction: float) -> None:
        if self.quiet:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        now = time.perf_counter()
        elapsed = now - self.start
        if self.tty:
            if now - self._last_draw < 0.2 and fraction < 1.0:
                return
            self._last_draw = now
            filled = int(30 * fraction)
            bar = "#" * filled + "-" * (30 - filled)
            end = "\n" if fraction >= 1.0 else ""
            self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}% {elapsed:6.1f}s{end}")
        else:
            decile = int(10 * fraction)
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self.stream.write(f"{self.label}: {100 * fraction:.0f}% ({elapsed:.1f} s)\n")
        self.stream.flush()
