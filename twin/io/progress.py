"""Progress reporting on stderr: a tqdm bar with rate and ETA on a terminal, periodic lines
otherwise.

On a terminal the bar is tqdm's (extra ``twin[progress]``, in the test extra too): percent,
elapsed time, the estimated time left and the rate; without tqdm a plain one-line bar. Off a
terminal (CI logs, pipes) it prints ``<label>: <percent>% (<elapsed> s)`` every 10 %, the
format scripts and tests read.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]

#: tqdm's line: label, percent, bar, elapsed<remaining and the rate in percent per second.
BAR_FORMAT = "{desc} {percentage:5.1f}%|{bar}| {elapsed}<{remaining}, {rate_fmt}"


def _tqdm():
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm


class Progress:
    """Callable progress reporter ``progress(fraction)``.

    On a terminal it draws a bar (tqdm's, with rate and ETA, redrawn at most every 0.2 s;
    a plain bar without tqdm); elsewhere it prints a line every 10 %. ``quiet=True``
    silences it. ``use_tqdm=False`` forces the plain bar.
    """

    def __init__(self, label: str, *, stream: TextIO | None = None, quiet: bool = False,
                 use_tqdm: bool = True):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self._last_draw = 0.0
        self._last_decile = -1
        self._bar = None
        tqdm = _tqdm() if (use_tqdm and self.tty and not quiet) else None
        if tqdm is not None:
            self._bar = tqdm(total=100.0, desc=label, file=self.stream, unit="%",
                             bar_format=BAR_FORMAT, mininterval=0.2, leave=True,
                             dynamic_ncols=True)

    def __call__(self, fraction: float) -> None:
        if self.quiet:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        if self._bar is not None:
            self._bar.update(100.0 * fraction - self._bar.n)
            if fraction >= 1.0:
                self._bar.close()
            return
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

    def close(self) -> None:
        """End the bar (also done when the fraction reaches 1)."""
        if self._bar is not None:
            self._bar.close()
