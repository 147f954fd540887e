"""twin.io.progress: tqdm's bar on a terminal, the plain periodic lines elsewhere."""

from __future__ import annotations

import io
import re

import pytest

from twin.io.progress import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_it_prints_a_line_every_ten_percent():
    out = io.StringIO()
    p = Progress("simulate x", stream=out)
    for k in range(101):
        p(k / 100)
    lines = out.getvalue().splitlines()
    assert len(lines) == 11  # 0 %, 10 %, ..., 100 %
    assert all(re.fullmatch(r"simulate x: \d+% \(\d+\.\d s\)", line) for line in lines)
    assert lines[-1].startswith("simulate x: 100% (")


def test_on_a_terminal_the_tqdm_bar_shows_rate_and_eta():
    pytest.importorskip("tqdm", reason="tqdm (extra twin[progress]) missing")
    out = _Tty()
    p = Progress("simulate x", stream=out)
    assert p._bar is not None
    for k in range(101):
        p(k / 100)
    text = out.getvalue()
    assert "simulate x 100.0%|" in text
    assert re.search(r"\d\d:\d\d<\d\d:\d\d, ", text)  # elapsed<remaining (the ETA)
    assert "%/s" in text  # the rate
    assert "simulate x: " not in text  # not the line format


def test_without_tqdm_the_terminal_gets_the_plain_bar():
    out = _Tty()
    p = Progress("run", stream=out, use_tqdm=False)
    p(1.0)
    assert re.search(r"\rrun \[#{30}\] 100\.0%", out.getvalue())


def test_quiet_prints_nothing():
    out = _Tty()
    p = Progress("run", stream=out, quiet=True)
    for k in range(11):
        p(k / 10)
    assert out.getvalue() == ""
