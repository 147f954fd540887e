"""Resource caps checked before anything is allocated.

Valid-looking input can ask for more memory or time than a machine has: ``--duration 1e9``
(a 1e13-step physics grid, 72.8 TiB), noise with ``bandwidth_hz = 1e8`` on a 0.3 s run
(4.47 GiB), a campaign with ``random = 1000000``, a 48 MB config file, ``--config /dev/zero``
or a FIFO (which never ends). :class:`Limits` holds the caps; each is overridable on the
command line (README, "Resource caps"):

======================  =============  ====================  ==================================
cap                     default        flag                  what it bounds
======================  =============  ====================  ==================================
``steps``               20 000 000     ``--max-steps``       physics steps of one run (the
                                                             σ2 grid holds one float per step
                                                             and per ε component: ~0.6 GB)
``noise_samples``       10 000 000     ``--max-noise-        samples of a noise disturbance
                                       samples``             (20 per cut-off period, ~0.3 GB
                                                             with the filter's temporaries)
``campaign_runs``       100 000        ``--max-runs``        runs of a campaign, counted
                                                             before they are expanded
``config_bytes``        1 048 576      ``--max-config-       size of a TOML or gains file
                                       bytes``               (the shipped ones are < 10 kB)
======================  =============  ====================  ==================================

Config files are read only from regular files (a FIFO, a device or a folder is refused before
it is opened), at most ``config_bytes + 1`` bytes. A new module beside the schema modules
(which are being converted); the checks that need the plant live in :mod:`twin.sim.limits`.
Layer: config.
"""

from __future__ import annotations

import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from twin.errors import ConfigError

__all__ = ["DEFAULT_LIMITS", "Limits", "read_config_json", "read_config_text"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Resource caps (see the module docstring for defaults, flags and reasons)."""

    steps: int = 20_000_000
    noise_samples: int = 10_000_000
    campaign_runs: int = 100_000
    config_bytes: int = 1 << 20

    def __post_init__(self) -> None:
        for name in ("steps", "noise_samples", "campaign_runs", "config_bytes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"limits.{name} must be an integer >= 1; got {value!r}")


DEFAULT_LIMITS = Limits()

_KINDS = ((stat.S_ISDIR, "folder"), (stat.S_ISFIFO, "FIFO"), (stat.S_ISCHR, "character device"),
          (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket"))


def read_config_text(path: str | Path, *, label: str = "config file",
                     max_bytes: int = DEFAULT_LIMITS.config_bytes) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``max_bytes`` long.

    Raises
    ------
    ConfigError
        Not a regular file (checked with ``stat`` before opening, so a FIFO cannot block),
        unreadable, larger than ``max_bytes`` (``--max-config-bytes``) or not UTF-8.
    """
    path = Path(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            kind = next((k for test, k in _KINDS if test(st.st_mode)), "special file")
            raise ConfigError(f"{label} must be a regular file; got {str(path)!r}, a {kind}")
        if st.st_size > max_bytes:
            raise ConfigError(f"{label} must be at most {max_bytes} bytes (--max-config-bytes); "
                              f"got {str(path)!r} of {st.st_size} bytes")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise ConfigError(f"{label} must be readable; got {str(path)!r} ({e.strerror})") from e
    if len(data) > max_bytes:  # it grew after the stat
        raise ConfigError(f"{label} must be at most {max_bytes} bytes (--max-config-bytes); "
                          f"got {str(path)!r} of more")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{label} must be UTF-8 text; got {str(path)!r} (byte {e.start}: "
                          f"{e.reason})") from e


def read_config_json(path: str | Path, *, label: str = "config file",
                     max_bytes: int = DEFAULT_LIMITS.config_bytes):
    """The parsed JSON of the regular file ``path`` (:func:`read_config_text`'s checks).

    Raises
    ------
    ConfigError
        As :func:`read_config_text`; not valid JSON; nested deeper than the parser recurses.
    """
    text = read_config_text(path, label=label, max_bytes=max_bytes)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{label} {path} must be valid JSON; {e}") from e
    except RecursionError as e:  # json recurses per nesting level
        raise ConfigError(f"{label} {path} must nest at most a few hundred levels deep; got "
                          "deeper nesting") from e
