"""Live recording in a sidecar process: the simulation sends chunks, another process encodes.

``twin simulate --rerun`` records through :func:`sidecar_recording`. It starts a child
process before the simulation loop (by ``fork`` where that is safe, see
:func:`fork_unsafe_reason`); the child imports Rerun, opens the stream with
:func:`twin.io.recording.open_recording` and converts, encodes and writes every chunk on the
other core while the loop runs. The loop's own cost per chunk is pickling its arrays into a
pipe (~0.2 ms for 2000 samples, measured); this process never imports ``rerun``.

Messages (tuples over two one-way pipes):

=================  ============================================================
parent -> child    ``("chunk", arrays)`` …, then ``("end",)``; ``("abort",)`` or EOF
child -> parent    ``("closed", n_samples)`` once the file is complete (footer
                   written), or ``("error", kind, message)`` at any time
=================  ============================================================

Atomicity: the parent creates the temporary file and renames it to the final name only
after ``closed`` (and after checking that every sample sent was written). On any exception
or interrupt in the parent, the child is told to abort and the temporary file is removed.
When the parent dies (SIGKILL included) its pipe end closes: the child sees EOF, removes the
temporary file and exits, so neither a truncated file nor an orphan process is left.
Ctrl-C reaches the whole process group; the child ignores SIGINT and leaves the decision to
the parent.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import multiprocessing
import os
import queue
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from twin.errors import ConfigError, RecordingError, TwinError
from twin.io import temporary_path
from twin.io.recording import ChunkSink, RecordingTarget, check_target, new_recording_id

__all__ = [
    "FORK_UNSAFE_MODULES",
    "PROCESS_NAME",
    "SidecarRecorder",
    "fork_unsafe_reason",
    "sidecar_recording",
    "sigint_blocked",
]

#: Modules whose native threads or global state are not made to survive ``fork``: Rerun's
#: runtime and sinks, Arrow's thread pools, MuJoCo's, numba's threading layers. When one is
#: imported (e.g. in a notebook or a test session that already used Rerun), the sidecar is
#: started by ``spawn`` instead.
FORK_UNSAFE_MODULES = ("rerun", "rerun_bindings", "pyarrow", "mujoco", "numba")
#: Name of the recording process (``ps``, ``top``; Linux ``/proc/<pid>/comm``, <= 15 bytes).
PROCESS_NAME = "twin-recording"
#: How long the parent waits, after the last sample, for the child to close the recording.
#: [s] Normally milliseconds: the child encodes while the loop runs. The bound covers the
#: child's own flush bound (:data:`twin.io.recording.FLUSH_TIMEOUT`, 60 s) plus a backlog.
FINISH_TIMEOUT = 120.0
#: How long the parent waits for the child to exit after it closed or was told to abort
#: before killing it. [s] It exits within milliseconds; a loaded machine may take longer.
EXIT_TIMEOUT = 10.0
#: Pipe capacity asked for on Linux (F_SETPIPE_SZ; 1 MiB is the unprivileged default
#: maximum): a 2000-sample chunk (~340 kB) fits, so ``send`` does not wait for the child.
#: [bytes] Elsewhere, or if refused, the default capacity (64 kB) is kept.
PIPE_BYTES = 1 << 20
#: A backlog of queued chunks is sent to Rerun as one batch of at most this many samples
#: (fewer ``send_columns`` calls; same data).
MAX_BATCH_SAMPLES = 20_000

_START_METHODS = ("fork", "spawn", "forkserver")


def fork_unsafe_reason() -> str | None:
    """Why starting the recording process by ``fork`` would be unsafe now; None if safe.

    Safe means: Linux (macOS system frameworks are not fork-safe and Windows has no fork),
    no other Python thread running, and none of :data:`FORK_UNSAFE_MODULES` imported. The
    OpenBLAS threads that numpy and scipy start are fine: OpenBLAS stops them in a
    ``pthread_atfork`` handler (checked: the parent and child have one thread after fork).

    Returns
    -------
    str or None
    """
    if not sys.platform.startswith("linux"):
        return f"fork is used on Linux only; got platform {sys.platform}"
    loaded = [m for m in FORK_UNSAFE_MODULES if m in sys.modules]
    if loaded:
        return f"{', '.join(loaded)} already imported"
    if threading.active_count() > 1:
        return f"{threading.active_count()} Python threads running"
    return None


def _start_method(requested: str | None) -> str:
    if multiprocessing.current_process().daemon:
        raise ConfigError("sidecar_recording must run in a process that may start children; "
                          "got a daemonic process (e.g. a multiprocessing pool worker): use "
                          "twin.io.recording.live_recording there")
    if requested is None:
        return "spawn" if fork_unsafe_reason() else "fork"
    if requested not in _START_METHODS:
        raise ConfigError(f"start_method must be one of {', '.join(_START_METHODS)} or None; "
                          f"got {requested!r}")
    if requested == "fork" and (why := fork_unsafe_reason()):
        raise ConfigError(f"start_method fork must be safe in this process; got {why}")
    return requested


# ----------------------------------------------------------------------------------------
# the parent's side
# ----------------------------------------------------------------------------------------
class SidecarRecorder(ChunkSink):
    """``simulate``'s ``on_chunk`` callback that hands chunks to the recording process.

    Build it with :func:`sidecar_recording`, which also finishes or aborts it. The interface
    is that of :class:`twin.io.recording.Recorder` (call, :meth:`send_rest`, :attr:`n_sent`),
    plus :meth:`end` to let the child close the file while this process goes on.

    Attributes
    ----------
    n_sent
        Samples sent so far.
    start_method
        ``"fork"`` or ``"spawn"`` (or ``"forkserver"``).
    pid
        Process id of the recording process.
    """

    def __init__(self, scenario, target: RecordingTarget, *, recording_id: str,
                 start_method: str):
        self.n_sent = 0
        self.start_method = start_method
        self._path = target.path
        self._tmp: Path | None = None
        self._ended = False
        self._done = False
        try:
            if target.path is not None:
                self._tmp = temporary_path(target.path)
            ctx = multiprocessing.get_context(start_method)
            data_r, self._data = ctx.Pipe(duplex=False)
            self._results, result_w = ctx.Pipe(duplex=False)
            _widen(self._data)
            # With fork the child holds copies of this side's ends; it closes them, so that
            # the parent's death reaches it as EOF.
            inherited = (self._data, self._results) if start_method == "fork" else ()
            self._process = ctx.Process(
                target=_child_main, name=PROCESS_NAME, daemon=True,
                args=(data_r, result_w, scenario, target, self._tmp, recording_id, inherited))
            with sigint_blocked():
                self._process.start()
            data_r.close()
            result_w.close()
        except BaseException as e:
            self._remove_tmp()
            if isinstance(e, OSError):
                raise RecordingError(f"the Rerun recording process must start; got "
                                     f"{type(e).__name__}: {e}") from e
            raise
        self.pid = self._process.pid

    # -- sending --------------------------------------------------------------------------
    def __call__(self, arrays) -> None:
        """Send one chunk (``simulate``'s ``on_chunk`` signature); non-blocking in practice.

        Raises
        ------
        RecordingError, ConfigError
            The recording process reported a failure or died.
        """
        self._poll()
        n = len(arrays["t"])
        if n == 0:
            return
        self._send(("chunk", arrays))
        self.n_sent += n

    send = __call__


    def end(self) -> None:
        """No more samples: the child flushes and closes the file while this process goes on."""
        if not self._ended:
            self._poll()
            self._send(("end",))
            self._ended = True

    # -- finishing ------------------------------------------------------------------------
    def finish(self) -> None:
        """Wait (at most :data:`FINISH_TIMEOUT`) for the closed file; rename it into place.

        Raises
        ------
        RecordingError
            The child failed, died, did not answer in time or wrote fewer samples than sent.
        """
        self.end()
        if not self._results.poll(FINISH_TIMEOUT):
            raise RecordingError(f"the Rerun recording process must close the recording within "
                                 f"{FINISH_TIMEOUT:g} s of the last sample; got no answer")
        _, n = self._receive()
        if n != self.n_sent:
            raise RecordingError(f"the recording must hold every sample sent; got {n} of "
                                 f"{self.n_sent}")
        if self._tmp is not None:
            os.replace(self._tmp, self._path)
        self._done = True
        self._data.close()  # EOF: the child exits
        self._reap()

    def abort(self) -> None:
        """Stop the child without a file: tell it, wait for its exit, remove the temporary file."""
        if self._done:
            return
        self._done = True
        with contextlib.suppress(OSError, ValueError):
            self._data.send(("abort",))
        self._data.close()
        self._reap()
        self._remove_tmp()

    # -- helpers --------------------------------------------------------------------------
    def _send(self, message) -> None:
        try:
            self._data.send(message)
        except OSError as e:  # BrokenPipeError: the child is gone; say why if it told us
            self._poll(EXIT_TIMEOUT)
            raise self._died() from e

    def _poll(self, timeout: float = 0.0) -> None:
        """Raise what the child reported, if anything (a poll syscall, ~µs)."""
        if self._results.poll(timeout):
            self._receive()

    def _receive(self):
        try:
            message = self._results.recv()
        except (EOFError, OSError):
            raise self._died() from None
        if message[0] == "error":
            _, kind, text = message
            if kind == "config":
                raise ConfigError(text)
            raise RecordingError(f"the Rerun recording process failed: {text}")
        return message

    def _died(self) -> RecordingError:
        self._process.join(EXIT_TIMEOUT)
        code = self._process.exitcode
        how = ("is still running" if code is None else
               f"was killed by signal {-code}" if code < 0 else f"exited with code {code}")
        return RecordingError(f"the Rerun recording process (pid {self.pid}) must run until the "
                              f"recording is closed; got: it {how}")

    def _reap(self) -> None:
        self._process.join(EXIT_TIMEOUT)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(EXIT_TIMEOUT)
        self._results.close()

    def _remove_tmp(self) -> None:
        if self._tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                self._tmp.unlink()


@contextlib.contextmanager
def sidecar_recording(scenario, target: RecordingTarget, *, recording_id: str | None = None,
                      start_method: str | None = None) -> Iterator[SidecarRecorder]:
    """:func:`twin.io.recording.live_recording`, with the Rerun work in a separate process.

    Start it before the loop (and, for ``fork``, before importing MuJoCo or numba). On
    normal exit it waits for the recording to be closed and renames the file to
    ``target.path``; on any exception, KeyboardInterrupt included, the child aborts and
    nothing appears under ``target.path``. Call :meth:`SidecarRecorder.end` after the last
    chunk to let the child close the file while this process writes its other outputs.

    Parameters
    ----------
    scenario
        The :class:`twin.config.Scenario` being run.
    target
        Where the recording goes.
    recording_id
        Rerun recording id; default :func:`twin.io.recording.new_recording_id`.
    start_method
        ``None``: ``fork`` when :func:`fork_unsafe_reason` finds nothing, else ``spawn``
        (which re-imports the ``__main__`` module: guard scripts with
        ``if __name__ == "__main__"``); or one of ``"fork"``, ``"spawn"``, ``"forkserver"``.

    Yields
    ------
    SidecarRecorder

    Raises
    ------
    ConfigError
        No viewer at the ``connect`` address, no display for ``spawn``, a bad start method;
        or reported by the child (the spawned viewer did not start).
    RecordingError
        The recording process failed, died or did not finish in time.
    """
    check_target(target)
    rec = SidecarRecorder(scenario, target, start_method=_start_method(start_method),
                          recording_id=recording_id or new_recording_id(scenario))
    try:
        yield rec
        rec.finish()
    except BaseException:
        rec.abort()
        raise


def _widen(conn) -> None:
    with contextlib.suppress(ImportError, AttributeError, OSError):
        import fcntl

        fcntl.fcntl(conn.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this (main) thread while a child process starts: the child inherits
    the blocked mask and can set SIGINT to be ignored before a Ctrl-C prints a traceback in
    its imports (the recording process here, the campaign's pool workers)."""
    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


# ----------------------------------------------------------------------------------------
# the child's side
# ----------------------------------------------------------------------------------------
class _AbortError(Exception):
    """The parent aborted the recording or went away."""


def _child_main(data, results, scenario, target, file, recording_id, inherited) -> None:
    """Entry point of the recording process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent decides
    signal.signal(signal.SIGTERM, _terminated)  # SIGTERM: remove the temporary file, end
    # The SDK's own log lines (e.g. three for a full disk) would precede the one line the
    # parent prints for the same failure; RUST_LOG set by the user still wins.
    os.environ.setdefault("RUST_LOG", "off")
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    for conn in inherited:
        conn.close()
    with contextlib.suppress(OSError):  # the name in ps/top (Linux)
        Path("/proc/self/comm").write_text(PROCESS_NAME)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(target=_read_pipe, args=(data, inbox), name=f"{PROCESS_NAME}-reader",
                     daemon=True).start()
    try:
        n = _record(inbox, scenario, target, file, recording_id)
        results.send(("closed", n))
        inbox.get()  # EOF once the parent has renamed the file, or abort / the parent died
    except _AbortError:
        pass
    except BaseException as e:  # reported in one line; the parent raises it
        kind = "config" if isinstance(e, ConfigError) else "recording"
        text = str(e) if isinstance(e, TwinError) else f"{type(e).__name__}: {e}"
        with contextlib.suppress(OSError):
            results.send(("error", kind, text))
        _remove(file)
        sys.exit(1)
    # After a rename the temporary name no longer exists; otherwise nobody else is left to
    # remove it (the parent died) or the parent removes it as well.
    _remove(file)


def _terminated(signum, frame) -> None:
    raise _AbortError


def _read_pipe(conn, inbox: queue.SimpleQueue) -> None:
    """Drain the pipe at once (the parent never waits on a full pipe) until EOF or abort."""
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            inbox.put(("eof",))
            return
        inbox.put(message)
        if message[0] == "abort":
            return


def _record(inbox: queue.SimpleQueue, scenario, target, file, recording_id) -> int:
    """Open the stream, send every chunk until ``end``, close it; return the samples written."""
    from twin.io.recording import open_recording

    with contextlib.ExitStack() as stack:
        with _pandas_blocked():  # import rerun, blueprint and static content
            rec = stack.enter_context(open_recording(scenario, target, file,
                                                     recording_id=recording_id))
        pending = None
        while True:
            message = pending if pending is not None else inbox.get()
            pending = None
            if message[0] == "end":
                break
            if message[0] != "chunk":
                raise _AbortError
            batch = [message[1]]
            n = len(message[1]["t"])
            while n < MAX_BATCH_SAMPLES:  # a backlog goes as one batch
                try:
                    message = inbox.get_nowait()
                except queue.Empty:
                    break
                if message[0] != "chunk":
                    pending = message
                    break
                batch.append(message[1])
                n += len(message[1]["t"])
            rec(batch[0] if len(batch) == 1 else
                {k: np.concatenate([c[k] for c in batch]) for k in batch[0]})
    return rec.n_sent


def _remove(file: Path | None) -> None:
    if file is not None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(file)


class _NoPandas(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] == "pandas":
            raise ModuleNotFoundError(f"{name} is not imported by the recording process",
                                      name=name)
        return None


@contextlib.contextmanager
def _pandas_blocked() -> Iterator[None]:
    """Keep pyarrow from importing pandas (~0.3 s CPU, measured) in the recording process.

    pyarrow (26) imports pandas on its first ``pa.array`` of a Python list, only to test
    whether the list is a pandas object (Rerun's blueprint and names are lists of str); the
    failed import is remembered, later conversions of numpy arrays never ask again, and
    nothing the recorder does needs pandas. No effect if pandas is already imported.
    """
    if "pandas" in sys.modules:
        yield
        return
    finder = _NoPandas()
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)
