"""Output folders: one folder per run, committed as a set, locked while a run writes it.

The design (the same for every command that writes a folder):

- **One folder per run by default.** Without ``--out`` a run gets a new folder
  ``twin-runs/<command>/<name>/<run id>/`` (run id ``YYYYMMDDTHHMMSS.mmm-xxxxxx``) and the link
  ``twin-runs/<command>/<name>/latest`` is moved to it; earlier runs stay as they were.
- **Committed as a set.** A run writes into a temporary sibling folder
  ``.<folder>.<random>.staging`` and only a finished run is renamed into place, with the
  list of its files in ``.twin-outputs.json`` (written last). A killed or failed run leaves
  no folder under the final name; an interrupted one (Ctrl-C, SIGTERM) removes its staging.
  Readers therefore never see a mix of two runs or a set missing files.
- **An explicit ``--out`` must be new or empty**; ``--force`` replaces an earlier run's
  folder as a whole (the old folder is moved aside, the new one renamed in, the old one
  removed). ``--force`` refuses a folder that holds files twin did not write (neither in its
  ``.twin-outputs.json`` nor one of the command's known output names).
- **One lock per folder.** ``.<folder>.lock`` beside it (``fcntl.flock``, held for the whole
  run) names its holder (pid, command, start time); a second run into the same folder is
  refused with exit 2 naming the holder. A campaign folder (resumed in place, not staged)
  takes the same lock.

Layer 4 (io). Linux/POSIX (``fcntl``); without it the lock is skipped.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fnmatch
import json
import os
import secrets
import shutil
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from twin.errors import ConfigError

__all__ = [
    "LATEST",
    "MANIFEST",
    "FolderLock",
    "StagedFolder",
    "folder_lock",
    "new_run_id",
    "staged_folder",
]

#: The completion list of a committed folder (written last, inside the staging folder).
MANIFEST = ".twin-outputs.json"
#: The link to the newest run beside per-run folders.
LATEST = "latest"
MANIFEST_FORMAT = "twin-outputs 1"


def new_run_id() -> str:
    """``YYYYMMDDTHHMMSS.mmm-xxxxxx`` (UTC time to the millisecond, 6 random hex digits):
    sorts by time, unique. (With whole seconds, two runs within one second sorted by their
    random digits.)"""
    now = _dt.datetime.now(_dt.UTC)
    return f"{now:%Y%m%dT%H%M%S}.{now.microsecond // 1000:03d}-{secrets.token_hex(3)}"


def _command() -> str:
    return " ".join(["twin", *sys.argv[1:3]]) if sys.argv else "twin"


# ----------------------------------------------------------------------------------------
# the lock
# ----------------------------------------------------------------------------------------
@dataclass(slots=True)
class FolderLock:
    """An exclusive, non-blocking lock on a folder: the file ``.<name>.lock`` beside it.

    Use :func:`folder_lock`. The file holds the holder as JSON (pid, command, since) and is
    removed on release (the inode is re-checked after locking, so a lock on a file that was
    just removed is never taken for the folder's lock).
    """

    folder: Path
    path: Path
    fd: int = -1

    def acquire(self, label: str) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(20):  # the holder may remove the file between open and lock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_holder(fd)
                os.close(fd)
                raise ConfigError(
                    f"{label} {str(self.folder)!r} must not be in use by another run; it is "
                    f"locked by {holder} ({self.path.name}): wait for that run or choose "
                    "another folder") from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                text = json.dumps({"pid": os.getpid(), "command": _command(),
                                   "since": _dt.datetime.now().isoformat(timespec="seconds")})
                os.ftruncate(fd, 0)
                os.pwrite(fd, text.encode("utf-8"), 0)
                return
            os.close(fd)
        raise ConfigError(f"{label} {str(self.folder)!r} must be lockable; its lock file "
                          f"{self.path} kept changing")  # pragma: no cover

    def release(self) -> None:
        if self.fd < 0:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()  # while still holding it: see the inode check in acquire
        os.close(self.fd)
        self.fd = -1


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
        return f"pid {info['pid']} ({info['command']}, since {info['since']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


@contextlib.contextmanager
def folder_lock(folder: str | Path, *, label: str = "--out") -> Iterator[FolderLock]:
    """Hold the lock of ``folder`` (see :class:`FolderLock`) for the ``with`` block.

    Raises
    ------
    ConfigError
        Another process holds it (exit 2; the message names the holder), or the lock file
        cannot be created (the folder's parent is not writable).
    """
    folder = Path(folder)
    lock = FolderLock(folder=folder, path=folder.parent / f".{folder.name}.lock")
    try:
        lock.acquire(label)
    except OSError as e:
        raise ConfigError(f"{label} must be a folder twin can create and write; got "
                          f"{str(folder)!r} ({e.strerror or type(e).__name__})") from e
    try:
        yield lock
    finally:
        lock.release()


# ----------------------------------------------------------------------------------------
# the staged folder
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class StagedFolder:
    """Where a run writes (:attr:`path`, the staging folder) and where it ends (:attr:`final`).

    Every output goes to ``path / name``; :meth:`at` maps a path under :attr:`final` (e.g.
    a ``--rrd`` inside the folder) to its place in the staging folder.
    """

    final: Path
    path: Path

    def at(self, target: str | Path) -> Path:
        """``target`` if it lies outside :attr:`final`; else its place under :attr:`path`."""
        target = Path(target)
        final_r, target_r = self.final.resolve(), target.resolve()
        if final_r == target_r or final_r in target_r.parents:
            return self.path / target_r.relative_to(final_r)
        return target


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.is_file() or p.is_symlink())


def _earlier_files(folder: Path) -> set[str]:
    try:
        info = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        return {str(f) for f in info.get("files", [])} if isinstance(info, dict) else set()
    except (OSError, ValueError):
        return set()


def _check_replaceable(final: Path, *, force: bool, known: Sequence[str], label: str) -> None:
    entries = _listing(final)
    if not entries:
        return
    if not force:
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        what = "of an earlier run " if (final / MANIFEST).exists() else ""
        raise ConfigError(f"{label} {str(final)!r} must be a new or empty folder; it holds "
                          f"{len(entries)} file(s) {what}({shown}): pass --force to replace "
                          "an earlier run, or choose another folder (without --out every run "
                          "gets its own folder)")
    listed = _earlier_files(final)
    foreign = [e for e in entries if e != MANIFEST and e not in listed
               and not any(fnmatch.fnmatch(e, pat) for pat in known)]
    if foreign:
        raise ConfigError(f"{label} {str(final)!r} must hold only twin's outputs to be replaced "
                          f"with --force; it holds {foreign[0]!r}, which twin did not write")


def _remove_stale(final: Path) -> None:
    """Staging and replaced folders of killed runs into ``final`` (under its lock)."""
    for stale in final.parent.glob(f".{final.name}.*"):
        if stale.is_dir() and stale.name.endswith((".staging", ".replaced")):
            shutil.rmtree(stale, ignore_errors=True)


def _point_latest(base: Path, run: Path) -> None:
    link = base / LATEST
    tmp = base / f".{LATEST}.{secrets.token_hex(4)}"
    os.symlink(run.name, tmp)
    try:
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def staged_folder(out: str | Path | None, *, default: str | Path | None = None,
                  force: bool = False, known: Sequence[str] = (),
                  label: str = "--out") -> Iterator[StagedFolder]:
    """A run's output folder, committed as a set (see the module docstring).

    Parameters
    ----------
    out
        The folder the user named (``--out``); None for a new per-run folder under
        ``default``.
    default
        ``twin-runs/<command>/<name>``: the per-run folders' parent (and its ``latest``).
    force
        Replace an earlier run's folder ``out``.
    known
        Glob patterns (relative paths) of the command's outputs: files ``--force`` may
        replace in a folder written before the manifest existed.

    Raises
    ------
    ConfigError
        (exit 2, before any work) ``out`` is a file, holds an earlier run (without
        ``--force``) or foreign files, is locked by another run, or its parent cannot be
        created or written.
    """
    if out is None:
        if default is None:
            raise ValueError("staged_folder needs out or default")  # a bug, not input
        base = Path(default)
        final = base / new_run_id()
    else:
        base = None
        final = Path(out)
    if final.exists() and not final.is_dir():
        raise ConfigError(f"{label} must be a folder; got {str(final)!r}, which is a file")
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{label} must be a folder twin can create and write; got "
                          f"{str(final)!r} ({e.strerror or type(e).__name__})") from e
    with folder_lock(final, label=label):
        if final.is_dir():
            _check_replaceable(final, force=force, known=known, label=label)
        _remove_stale(final)
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".staging",
                                            dir=final.parent))
            os.chmod(staging, 0o777 & ~_umask())
        except OSError as e:
            raise ConfigError(f"{label} must be a folder twin can create and write; got "
                              f"{str(final)!r} ({e.strerror or type(e).__name__})") from e
        try:
            yield StagedFolder(final=final, path=staging)
            _commit(staging, final)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    if base is not None:
        with contextlib.suppress(OSError):  # the run is committed; the link is a convenience
            _point_latest(base, final)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _commit(staging: Path, final: Path) -> None:
    from twin.io.files import write_json

    write_json(staging / MANIFEST, {
        "format": MANIFEST_FORMAT, "command": _command(), "pid": os.getpid(),
        "committed": _dt.datetime.now().isoformat(timespec="seconds"),
        "files": _listing(staging)})
    if final.is_dir():
        old = final.parent / f".{final.name}.{secrets.token_hex(4)}.replaced"
        os.rename(final, old)
        os.rename(staging, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(staging, final)
