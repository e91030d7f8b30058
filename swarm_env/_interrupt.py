"""Ctrl-C outside the command's own handler: one line on stderr and exit code 130, at any moment.

``install_quiet_interrupt`` makes SIGINT end the process at once with the command's one-line message (written with
``os.write``, so it needs no Python object that a half-finished import might lack) and exit code 130, the code a
shell gives a command that Ctrl-C ended. The command installs it before its heavy imports (``swarm_env/__init__``)
and again after its run (interpreter shutdown joins threads, where a KeyboardInterrupt prints a traceback); during
the run a handler that raises KeyboardInterrupt is in place, so the run's ``except KeyboardInterrupt`` cleans up as it
should.

That handler holds the interrupt back while the JIT compiler is on the stack. Numba's compiler calls back into Python
through ctypes, and a KeyboardInterrupt raised inside such a callback is printed as "Exception ignored" and dropped:
the command then runs on as if Ctrl-C had never been pressed, or fails later on a half-built kernel. So the handler
tries again a moment later, until the compile has returned. Imports nothing but built-in modules.
"""

from __future__ import annotations

import _thread
import os
import signal
import time

MESSAGE = b"swarm-env: error: interrupted; the previous output files were left as they were\n"
EXIT_CODE = 130
RETRY_S = 0.02
"""How long an interrupt held back during a compile waits before it is tried again."""
HELD_IN = ("numba", "llvmlite")
"""The packages whose frames hold an interrupt back: a KeyboardInterrupt raised in them may be dropped."""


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


def _in_held_code(frame: object) -> bool:
    """Whether a frame of ``HELD_IN`` is on the stack that ends in ``frame``."""
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).partition(".")[0] in HELD_IN:  # type: ignore[attr-defined]
            return True
        frame = frame.f_back  # type: ignore[attr-defined]
    return False


def _try_again(main_thread: int) -> None:
    time.sleep(RETRY_S)
    # A real signal where there are signals, not ``_thread.interrupt_main``: it also wakes a main thread that sleeps
    # or waits.
    kill = getattr(signal, "pthread_kill", None)
    if kill is None:
        _thread.interrupt_main(signal.SIGINT)
    else:
        kill(main_thread, signal.SIGINT)


def _raise_outside_compiles(signum: int, frame: object) -> None:
    if _in_held_code(frame):  # Python runs signal handlers in the main thread only
        _thread.start_new_thread(_try_again, (_thread.get_ident(),))
        return
    raise KeyboardInterrupt


def restore_python_interrupt() -> None:
    """SIGINT raises KeyboardInterrupt again, for a run that cleans up after itself; held back while the JIT compiler
    runs, and raised as soon as it has returned."""
    try:
        signal.signal(signal.SIGINT, _raise_outside_compiles)
    except (ValueError, OSError):
        pass
