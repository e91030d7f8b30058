"""Ctrl-C outside the command's own handler: one line on stderr and exit code 130, at any moment.

``install_quiet_interrupt`` makes SIGINT end the process at once with the command's one-line message (written with
``os.write``, so it needs no Python object that a half-finished import might lack) and exit code 130, the code a
shell gives a command that Ctrl-C ended. The command installs it before its heavy imports (``swarm_env/__init__``)
and again after its run (interpreter shutdown joins threads, where a KeyboardInterrupt prints a traceback); during
the run Python's own handler is back in place, so the run's ``except KeyboardInterrupt`` cleans up as it should.
Imports nothing but ``os`` and ``signal``.
"""

from __future__ import annotations

import os
import signal

MESSAGE = b"swarm-env: error: interrupted; the previous output files were left as they were\n"
EXIT_CODE = 130


def _quit(signum: int, frame: object) -> None:
    try:
        os.write(2, MESSAGE)
    finally:
        os._exit(EXIT_CODE)


def install_quiet_interrupt() -> None:
    """SIGINT ends the process with ``MESSAGE`` and ``EXIT_CODE`` (main thread only; elsewhere a no-op)."""
    try:
        signal.signal(signal.SIGINT, _quit)
    except (ValueError, OSError):  # not the main thread, or no signals here
        pass


def release_held_interrupt() -> None:
    """Deliver a SIGINT held by the signal mask this process started with (a parent may start the command with
    SIGINT blocked so that Ctrl-C waits for the command's handler): from here on it is never held."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is not None:
        try:
            mask(signal.SIG_UNBLOCK, {signal.SIGINT})
        except (ValueError, OSError):
            pass


def restore_python_interrupt() -> None:
    """SIGINT raises KeyboardInterrupt again (Python's own handler), for a run that cleans up after itself."""
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    except (ValueError, OSError):
        pass
