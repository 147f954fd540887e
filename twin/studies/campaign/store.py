"""The campaign folder: manifest, part files, resume and merge (:func:`run_campaign`).

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
Rows are appended to ``DIR/parts/`` one atomically written part file per batch; a
second call on the same folder runs only the missing rows.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.errors import ConfigError, TwinError
from twin.io import write_json, write_text
from twin.studies.campaign.executors import LocalExecutor, execute_task, tasks
from twin.studies.campaign.expansion import expand
from twin.studies.campaign.spec import (
    CAMPAIGN_FORMAT,
    COLUMNS,
    MANIFEST,
    PARTS_DIR,
    RUN_ID_LENGTH,
    SESSIONS,
    CampaignSpec,
    RunSpec,
)

#: Column name -> type name of :data:`COLUMNS`.
COLUMN_KINDS = {name: kind for name, kind, _ in COLUMNS}

__all__ = [
    "CampaignResult",
    "load_rows",
    "run_campaign",
]


# ----------------------------------------------------------------------------------------
# orchestration: part files, resume, merge
# ----------------------------------------------------------------------------------------
def _spec_hash(runs: Sequence[RunSpec]) -> str:
    text = "\n".join(r.run_id for r in runs)
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:RUN_ID_LENGTH]


def _check_manifest(out: Path, spec: CampaignSpec, runs: Sequence[RunSpec]) -> None:
    import twin

    h = _spec_hash(runs)
    path = out / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as e:  # ValueError: JSON, UTF-8
            raise ConfigError(f"--out {out} must hold a readable {MANIFEST}; got {e}") from e
        if not isinstance(old, dict):
            raise ConfigError(f"--out {out} must hold a {MANIFEST} that is a JSON object; got "
                              f"{type(old).__name__} (a damaged or foreign folder)")
        if old.get("spec_hash") != h:
            raise ConfigError(
                f"--out {out} must hold this campaign to resume it; it holds campaign "
                f"{old.get('name')!r} with other runs (spec hash {old.get('spec_hash')} != "
                f"{h}): choose another --out")
        return
    write_json(path, {"format": CAMPAIGN_FORMAT, "name": spec.name, "source": spec.source,
                      "spec_hash": h, "n_runs": len(runs), "gains": spec.gains.name,
                      "twin_version": twin.__version__})


def _write_part(parts: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    ids = sorted(r["run_id"] for r in rows)
    name = "part-" + hashlib.sha256("\n".join(ids).encode("ascii")).hexdigest()[:16] + ".jsonl"
    text = "".join(json.dumps(dict(r), allow_nan=False) + "\n" for r in rows)
    return write_text(parts / name, text)


def load_rows(parts: Path) -> dict[str, dict[str, Any]]:
    """Rows of every part file in ``parts`` by run id (the first of duplicates wins).

    Raises
    ------
    ConfigError
        A part file is not valid JSON lines of row objects (part files are written
        atomically, so this means it was edited or the disk is damaged): exit 2.
    """
    rows: dict[str, dict[str, Any]] = {}
    if not parts.is_dir():
        return rows
    for path in sorted(parts.glob("part-*.jsonl")):
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"part file {path} must be readable UTF-8 text; got {e}") from e
        for n, line in enumerate(lines, 1):
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError) as e:
                raise ConfigError(f"part file {path} line {n} must be JSON; {e}") from e
            if not isinstance(row, dict) or not isinstance(row.get("run_id"), str):
                raise ConfigError(f"part file {path} line {n} must be a row object with a "
                                  f"run_id; got {line[:60]!r}")
            _check_row(row, f"part file {path} line {n}")
            rows.setdefault(row["run_id"], row)
    return rows


_KINDS = {"str": (str,), "int": (int,), "float": (int, float), "bool": (bool,)}


def _check_row(row: Mapping[str, Any], where: str) -> None:
    """Every column of :data:`COLUMNS` present with its type (or null); no other key."""
    import math

    extra = sorted(set(row) - set(COLUMN_KINDS))
    if extra:
        raise ConfigError(f"{where} must hold only result columns; got {extra[0]!r}")
    for name, kind in COLUMN_KINDS.items():
        if name not in row:
            raise ConfigError(f"{where} must have the column {name!r} (an edited or foreign "
                              "row)")
        v = row[name]
        if v is None:
            continue
        ok = isinstance(v, _KINDS[kind]) and (kind == "bool" or not isinstance(v, bool))
        if ok and kind == "float":
            ok = math.isfinite(v)
        if not ok:
            raise ConfigError(f"{where} column {name!r} must be a {kind} or null; got {v!r}")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CampaignResult:
    """A finished campaign.

    Attributes
    ----------
    spec
        The campaign.
    rows
        One row per run, in campaign order.
    executed
        Runs executed in this call (the others were resumed from part files).
    wall_time
        Wall-clock time of this call. [s]
    executor
        What ran it (the executor's label).
    sessions
        Every call on this folder so far, this one last: dicts with ``executed`` (rows
        written), ``wall_time_s`` and ``executor``; interrupted calls included.
    """

    spec: CampaignSpec
    rows: tuple[dict[str, Any], ...]
    executed: int
    wall_time: float
    executor: str
    sessions: tuple[dict[str, Any], ...] = ()

    @property
    def total_wall_time(self) -> float:
        """Wall-clock time of all calls on the folder. [s]"""
        return sum(s["wall_time_s"] for s in self.sessions)


def _read_sessions(out: Path) -> list[dict[str, Any]]:
    path = out / SESSIONS
    try:
        sessions = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return []
    except (OSError, ValueError, RecursionError) as e:  # ValueError: JSON, UTF-8
        raise ConfigError(f"--out {out} must hold a readable {SESSIONS}; got {e}") from e
    if not isinstance(sessions, list) or not all(
            isinstance(s, dict) and isinstance(s.get("wall_time_s"), int | float)
            for s in sessions):
        raise ConfigError(f"--out {out} must hold a {SESSIONS} that is a list of session "
                          f"objects; got {type(sessions).__name__} (a damaged folder)")
    return sessions


def run_campaign(spec: CampaignSpec, out: str | Path, *, executor=None,
                 progress: Callable[[float], None] | None = None,
                 on_batch: Callable[[Path], None] | None = None) -> CampaignResult:
    """Run (or resume) ``spec`` with results in ``out``.

    Rows already in ``out/parts/`` are not run again. Finished rows are appended in batches of
    ``spec.batch_size``, each batch one part file written atomically; rows finished when the
    call is interrupted (any exception, Ctrl-C) are written out before it propagates. The
    returned rows are read back from the part files.

    Parameters
    ----------
    executor
        :class:`LocalExecutor` (default) or :class:`DaskExecutor`.
    progress
        Called with the completed fraction after each run.
    on_batch
        Called with the path of each part file after it is written.

    Raises
    ------
    ConfigError
        ``out`` holds a different campaign.
    """
    out = Path(out)
    runs = expand(spec)
    executor = LocalExecutor() if executor is None else executor
    out.mkdir(parents=True, exist_ok=True)
    _check_manifest(out, spec, runs)
    parts = out / PARTS_DIR
    for stale in parts.glob(".*.part") if parts.is_dir() else ():
        stale.unlink()  # temporaries of a killed writer; never complete by construction
    done = load_rows(parts)
    pending = [r for r in runs if r.run_id not in done]
    total = len(runs)
    finished = total - len(pending)
    start = time.perf_counter()
    buffer: list[dict[str, Any]] = []
    if progress is not None:
        progress(finished / total)
    # Runs sharing a σ2 realisation go to one task (realised once, compiled together).
    work = tasks(pending, workers=getattr(executor, "workers", 1),
                 shared=getattr(executor, "shares_realisations", False))
    rows_iter = executor.imap_unordered(execute_task, work)
    written = 0
    try:
        for task_rows in rows_iter:
            for row in task_rows:
                buffer.append(row)
                finished += 1
                if progress is not None:
                    progress(finished / total)
                if len(buffer) >= spec.batch_size:
                    path = _write_part(parts, buffer)
                    written += len(buffer)
                    buffer = []
                    if on_batch is not None:
                        on_batch(path)
    finally:
        with contextlib.suppress(AttributeError):
            rows_iter.close()  # stop the executor (cancel what has not started)
        if buffer:
            _write_part(parts, buffer)
            written += len(buffer)
        wall = time.perf_counter() - start
        sessions = [*_read_sessions(out), {"executed": written, "wall_time_s": wall,
                                           "executor": executor.label}]
        write_json(out / SESSIONS, sessions)
    by_id = load_rows(parts)
    missing = [r.run_id for r in runs if r.run_id not in by_id]
    if missing:  # pragma: no cover - the loop above returns only when every run finished
        raise TwinError(f"campaign must have a row for every run; {len(missing)} missing")
    rows = tuple(dict(by_id[r.run_id], index=r.index) for r in runs)
    return CampaignResult(spec=spec, rows=rows, executed=len(pending), wall_time=wall,
                          executor=executor.label, sessions=tuple(sessions))
