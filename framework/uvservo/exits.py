"""Exit codes of the command line, and the lines a command prints as a run ends.

Imports only the standard library, so that ``uvservo`` starts fast and a
signal during start-up meets no half-imported package. Every command
(``run``, ``plot``, ``teach``, ``servo``, ``compare``, ``reproduce``,
``sweep``) returns one of :data:`EXIT_CODES`; ``docs/reliability.md`` says
when.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys

__all__ = [
    "EXIT_CONVERGED", "EXIT_NOT_CONVERGED", "EXIT_USAGE", "EXIT_COMPONENT_ERROR", "EXIT_OUTPUT_ERROR", "EXIT_CODES",
    "say", "run_exit_code", "INTERRUPTING_SIGNALS", "ignore_signals_at_exit",
]

EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_USAGE, EXIT_COMPONENT_ERROR, EXIT_OUTPUT_ERROR = 0, 1, 2, 3, 4
#: every exit code a command returns
EXIT_CODES = (EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_USAGE, EXIT_COMPONENT_ERROR, EXIT_OUTPUT_ERROR)
#: the signals that interrupt a command: Ctrl-C, kill, a closed terminal
INTERRUPTING_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
_AT_EXIT: list[bool] = []


def ignore_signals_at_exit() -> None:
    """Once per process: as it exits, ignore the interrupting signals that have Python handlers.

    Python's shutdown puts such handlers back to the default, so a late
    signal would kill a process whose results are all written and replace
    its exit code; an ignored signal is left ignored.
    """
    if not _AT_EXIT:
        _AT_EXIT.append(True)
        atexit.register(_ignore_python_handled_signals)


def _ignore_python_handled_signals() -> None:
    for s in INTERRUPTING_SIGNALS:
        try:
            if callable(signal.getsignal(s)):
                signal.signal(s, signal.SIG_IGN)
        except (OSError, ValueError):  # not the main thread
            pass


def say(text: str = "", err: bool = False) -> None:
    """Print a line; a stream that is gone (a closed terminal, a closed pipe) is dropped, not raised."""
    stream = sys.stderr if err else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):
        _silence(stream)


def _silence(stream) -> None:
    try:
        fd = stream.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)  # Python's own flush at exit then writes nowhere instead of failing
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def run_exit_code(status: str, traceback: str | None, reason: str | None, failure: Exception | None) -> int:
    """Say what a finished run leaves unsaid on stderr (a component's traceback, what was not written); its exit code.

    4 (results not all written) wins over 3 (a component raised), which wins
    over 0 (converged) and 1 (any other status).
    """
    if status == "component_error":
        say(f"uvservo: a component raised an unexpected error:\n{(traceback or reason or '').rstrip()}", err=True)
    if failure is not None:
        say(f"uvservo: error: {failure}", err=True)
        return EXIT_OUTPUT_ERROR
    if status == "component_error":
        return EXIT_COMPONENT_ERROR
    return EXIT_CONVERGED if status == "converged" else EXIT_NOT_CONVERGED
