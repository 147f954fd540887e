"""Command-line interface ``twin``: parses, loads configuration, calls the library, writes files.

No math lives here. Every error a user can cause is printed as one line on stderr and
mapped to an exit code (also in README):

====  ==================================================================
code  meaning
====  ==================================================================
0     success
1     internal error (a bug; rerun with ``--debug`` for the traceback)
2     bad input: usage, configuration, parameter (ConfigError, ParameterError); files
      that are not UTF-8 or nest too deep; damaged campaign state files; numbers that
      would overflow (beyond 1e15 steps; |y_d| or a disturbance peak >= 1e9); an
      output folder that is a file or not writable (checked before any work);
      --rrd or --log-out naming another output of the run; a log the loader refuses
      (twin replay); a resource cap exceeded (--max-steps,
      --max-noise-samples, --max-runs, --max-config-bytes; checked before allocating)
3     synthesis or planning failed: infeasible LMI or move, inaccurate solve, solver panic, failed
      verification, or a gains file failing the re-check on load (without --unverified);
      a calibration that did not converge from any start
4     simulation failed: divergence, non-finite state, physics engine error
5     a check failed: cross-check tolerance, reproduction or campaign acceptance, the
      verdict of ``simulate --check``, replay --check consistency, the experiment's
      |x2| envelope
6     the environment failed: the Rerun recording process failed, died or did not finish;
      a write failed for want of space, on a read-only filesystem, without permission or
      with an I/O error (ENOSPC, EDQUOT, EROFS, EACCES, EPERM, EIO) after the run started;
      the output folder then holds no partial set
130   interrupted (Ctrl-C); no partial file is left under a final name
143   terminated (SIGTERM), handled as Ctrl-C: finished campaign rows written, no partial
      file, pool workers stopped
====  ==================================================================

Package layout: :mod:`twin.cli.common` (exit codes, the parser class, shared options and run
files) and one module per command (:mod:`.simulate`, :mod:`.synthesize`, :mod:`.crosscheck`,
:mod:`.reproduce`, :mod:`.campaign`, :mod:`.bench`, :mod:`.limits`, :mod:`.linearize`,
:mod:`.export_fmu`, :mod:`.experiment`, :mod:`.calibrate`, :mod:`.replay`,
:mod:`.scenario`), each with
``register(sub)`` and its handler. Layer 7 (top): it may import every layer; nothing imports
it. Importing it loads no heavy dependency (each command imports the library inside its
handler).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import errno
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence

from twin.cli import (
    bench,
    calibrate,
    campaign,
    crosscheck,
    experiment,
    export_fmu,
    limits,
    linearize,
    replay,
    reproduce,
    scenario,
    simulate,
    synthesize,
)
from twin.cli.common import (
    EXIT_CHECK_FAILED,
    EXIT_ENVIRONMENT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    Parser,
)
from twin.cli.reproduce import README_END, README_START
from twin.errors import Terminated, TwinError

__all__ = ["EXIT_CHECK_FAILED", "README_END", "README_START", "build_parser", "main", "run"]


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` argument parser with all subcommands."""
    parser = Parser(prog="twin", description=__doc__.split("\n")[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")

    for command in (simulate, scenario, synthesize, crosscheck, reproduce, campaign, bench,
                    limits, linearize, export_fmu, experiment, calibrate, replay):
        command.register(sub)
    return parser


#: errno values of a write that failed because of the machine, not the input or a bug.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES,
                                errno.EPERM, errno.EIO})


def _raise_terminated(signum, frame) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`twin.errors.Terminated` (a KeyboardInterrupt) in this process.

    Only from the main thread and only when SIGTERM has its default action (a caller that
    installed its own handler keeps it); the previous handler comes back afterwards.
    """
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    if debug:  # accepted anywhere on the line, before or after the subcommand
        argv = ["--debug", *(a for a in argv if a != "--debug")]
    try:
        with _sigterm_as_interrupt():
            parser = build_parser()
            args = parser.parse_args(argv)
            if getattr(args, "handler", None) is None:
                parser.print_help()
                return EXIT_OK
            return int(args.handler(args))
    except Terminated:
        print("twin: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except TwinError as e:
        if debug:
            raise
        print(f"twin: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:
        if debug:
            raise
        if e.errno not in ENVIRONMENT_ERRNOS:
            return _internal(e)
        where = f" ({e.filename})" if e.filename else ""
        print(f"twin: error: the environment failed: {e.strerror or e}{where}; no partial "
              f"output was left under a final name", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except Exception as e:  # the CLI never shows a traceback unless --debug
        if debug:
            raise
        return _internal(e)


def run() -> None:
    """The ``twin`` command (and ``python -m twin.cli``): :func:`main`, then the process ends.

    When no other thread is left, the end is a normal exit (every ``atexit`` handler run,
    output flushed) without the interpreter's teardown of its modules: with the compiled
    kernels loaded that teardown took ~0.35 s after the work was done and every output
    written (numba's and LLVM's objects freed one by one), a sixth of a ``twin replay``.
    Otherwise, or where the interpreter lacks ``atexit._run_exitfuncs``, the exit is the
    ordinary one. :func:`main` itself (called by tests and other programs) returns as before.
    """
    code = main()
    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    others = [t for t in threading.enumerate()
              if t is not threading.current_thread() and not t.daemon and t.is_alive()]
    if run_exitfuncs is None or others:
        # the ordinary exit: it also runs the thread pools' own exit hooks, which a thread
        # still alive here may wait for
        sys.exit(code)
    run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _internal(e: BaseException) -> int:
    print(f"twin: internal error: {type(e).__name__}: {e} (rerun with --debug)",
          file=sys.stderr)
    return EXIT_INTERNAL
