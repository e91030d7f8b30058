"""Worker processes of an evaluation: a worker ends as soon as the process that started it ends.

The harness's pool workers and the isolated policy workers (``swarm_env.evaluation.isolation``) both call
``die_with`` at start-up.
"""

from __future__ import annotations

import os


def die_with(pid: int) -> None:
    """End this worker as soon as process ``pid`` ends, even by SIGKILL, instead of computing for nobody.

    Two mechanisms: on Linux ``PR_SET_PDEATHSIG`` kills the worker when its direct parent (the fork server) dies;
    and a daemon thread waits on a pidfd of ``pid`` (or polls it each second where pidfds do not exist) and exits
    the process when ``pid`` is gone. A worker blocked on the pool's queue sees the parent's pipe close as well."""
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    try:
        fd: int | None = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    if not _alive(pid):
        os._exit(1)

    def watch() -> None:
        if fd is not None:
            import select

            select.select([fd], [], [])
        else:
            import time

            while _alive(pid):
                time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
