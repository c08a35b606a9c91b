"""Child processes that die with their parent, whatever ends the parent (even SIGKILL).

:func:`die_with_parent` is called first thing in a child (a sweep's or a comparison's worker,
the Meshcat server): on Linux it asks the kernel for SIGKILL when the parent ends
(``PR_SET_PDEATHSIG``), and on every system it starts a watchdog thread that ends the child
as soon as it is re-parented (its parent id changes). :func:`worker_pool` is a process pool
whose workers do so, ignore Ctrl-C (the parent stops them) and are terminated, not waited
for, when the pool is left by an exception (Ctrl-C, SIGTERM, a failing flight).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

__all__ = [
    "die_with_parent",
    "child_lifeline",
    "lifeline_code",
    "worker_pool",
    "terminate_pool",
    "check_workers",
    "Terminated",
    "request_stop",
    "raise_if_stop_requested",
    "stop_aware_unraisablehook",
    "clear_stop",
]

class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where the command is, so that it stops like on Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


_STOP: dict[str, int | None] = {"signum": None}


def request_stop(signum: int, frame=None) -> None:
    """Signal handler: remember the stop, then raise :class:`Terminated`. If the exception
    is swallowed (a signal handler can run inside a finaliser or an at-fork hook, whose
    exceptions Python only reports, see :func:`stop_aware_unraisablehook`),
    :func:`raise_if_stop_requested` raises it again at the next finished flight (sweeps,
    comparisons) or within 1000 steps (a run)."""
    _STOP["signum"] = signum
    raise Terminated(signum)


def stop_aware_unraisablehook(previous):
    """A ``sys.unraisablehook`` that stays silent on a :class:`Terminated` (or Ctrl-C) that
    Python could not raise (it came while a finaliser or an at-fork hook ran): the stop is
    remembered and raised again by :func:`raise_if_stop_requested`, so the user sees the one
    line of a stop, not a traceback. Everything else goes to ``previous``."""

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            if not isinstance(unraisable.exc_value, Terminated):
                _STOP["signum"] = _STOP["signum"] or int(signal.SIGINT)
            return
        previous(unraisable)

    return hook


def raise_if_stop_requested() -> None:
    """Raise :class:`Terminated` if a stop signal came and the command is still going."""
    signum = _STOP["signum"]
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    if signum is not None:
        raise Terminated(signum)


def clear_stop() -> None:
    """Forget a stop request (a new command starts)."""
    _STOP["signum"] = None


_PR_SET_PDEATHSIG = 1
_WATCH_PERIOD_S = 0.2


def die_with_parent(parent_pid: int) -> None:
    """End this process when the process ``parent_pid`` (its parent) ends."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent ended before the request took effect
        os._exit(1)

    def watch() -> None:
        import time

        while os.getppid() == parent_pid:
            time.sleep(_WATCH_PERIOD_S)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="quadmanip-lifeline").start()


def child_lifeline() -> None:
    """A ``preexec_fn`` for ``subprocess``: the child gets SIGKILL when this process ends
    (Linux; elsewhere it does nothing). The child's own code may add
    :func:`die_with_parent` for the watchdog."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)


def lifeline_code(parent_pid: int) -> str:
    """Python source that a ``python -c`` child runs first to die with ``parent_pid``."""
    return f"from quadmanip._lifeline import die_with_parent; die_with_parent({int(parent_pid)})\n"


def _init_worker(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops us
    for name in ("SIGTERM", "SIGHUP"):  # the parent's handlers (inherited by fork) are not ours
        sig = getattr(signal, name, None)
        if sig is not None:
            signal.signal(sig, signal.SIG_DFL)
    die_with_parent(parent_pid)


def check_workers(workers, what: str = "workers") -> int:
    """``workers`` as an int within ``BOUNDS["workers"]``, else a ParameterError naming it."""
    from .errors import ParameterError
    from .scenario_bounds import BOUNDS

    bound = BOUNDS["workers"]
    ok = isinstance(workers, int) and not isinstance(workers, bool)
    if not ok or not bound.lo <= workers <= bound.hi:
        raise ParameterError(
            f"{what} {workers!r} is not accepted: expected an integer number of worker "
            f"processes in [{int(bound.lo)}, {int(bound.hi)}]"
        )
    return workers


def terminate_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started, kill the workers by their pid (SIGKILL:
    a worker holds nothing to save, its flight is discarded, and no Python handler it may
    have inherited from this process runs in it)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.kill()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=10.0)


@contextlib.contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``workers`` processes that die with this one; on an
    exception (Ctrl-C, SIGTERM turned into one, a failing task) the workers are terminated
    at once instead of finishing their tasks."""
    pool = ProcessPoolExecutor(
        max_workers=check_workers(workers), initializer=_init_worker, initargs=(os.getpid(),)
    )
    try:
        yield pool
    except BaseException:
        terminate_pool(pool)
        raise
    pool.shutdown(wait=True)
