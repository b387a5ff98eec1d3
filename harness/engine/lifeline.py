"""Processes that end together: worker processes die with their parent, and a stopped
suite or sweep knows which signal stopped it (SIGTERM: exit 143, SIGINT: 130); signals held
while a command writes what it has (:class:`Deferred`, :class:`Finishing`).

A pool worker asks the kernel for SIGKILL when its parent dies (Linux
``PR_SET_PDEATHSIG``), so a parent killed with SIGKILL leaves no worker behind; where that
is not available, a thread in the worker watches the parent's process id instead.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143
_PR_SET_PDEATHSIG = 1

#: the last SIGINT or SIGTERM this process was asked to stop by (None: none)
received: int | None = None


def note(signum: int) -> None:
    """Remember the signal that asked this process to stop."""
    global received
    received = signum


def exit_code() -> int:
    """130 after SIGINT (or no signal), 143 after SIGTERM."""
    return EXIT_TERMINATED if received == signal.SIGTERM else EXIT_INTERRUPTED


def signal_name() -> str:
    return signal.Signals(received).name if received else "SIGINT"


def die_with_parent(parent: int | None = None) -> None:
    """In a worker: end when the parent process ends, however it ends."""
    parent = parent if parent is not None else os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before the request
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="helicosim-parent-watch", daemon=True).start()


class sigint_ignored:
    """SIGINT ignored while the block runs (child processes started in it inherit that, across
    exec too), then the previous handler back; only in the main thread."""

    def __enter__(self):
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        return self

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def quiet_dask(level: int = logging.CRITICAL) -> None:
    """Dask's own loggers (scheduler, nanny, worker) and those of the tornado event loop it
    runs on (which report a callback cancelled by Ctrl-C as an error) say only what is critical;
    with ``level`` above CRITICAL, nothing (after an interrupt the scheduler logs every comm the
    shutdown closes, CommClosedError with a traceback, which is no news either)."""
    for name in ["tornado", "tornado.application", *logging.root.manager.loggerDict]:
        if name.split(".")[0] in ("distributed", "tornado"):
            logging.getLogger(name).setLevel(level)


class Deferred:
    """The Python handlers of SIGINT and SIGTERM, called only by :meth:`deliver` while the
    block runs (main thread only; a signal ignored or left to the system stays so): a
    KeyboardInterrupt raised inside a wait on other threads' locks could leave one of them
    held (the process then hangs at exit), so it is raised between the waits instead."""

    def __init__(self) -> None:
        self.previous: dict[int, Callable] = {}
        self.pending: list[int] = []

    def __enter__(self) -> Deferred:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handler = signal.getsignal(sig)
                if callable(handler):
                    self.previous[sig] = handler
                    signal.signal(sig, self._note)
        return self

    def _note(self, signum: int, frame: object) -> None:
        self.pending.append(signum)

    def deliver(self) -> None:
        """Call the handlers of the signals received since the last call, in their order."""
        while self.pending:
            signum = self.pending.pop(0)
            self.previous[signum](signum, None)

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)


class Finishing:
    """Ctrl-C and SIGTERM held while a suite or sweep writes what it has (its table, summary,
    reports): they are written whole, then ``interrupted`` says whether a signal came meanwhile
    (a second Ctrl-C after the first stopped the runs, say). Main thread only; SIGTERM is
    Ctrl-C's twin here (:func:`sigterm_as_interrupt`: the exit code follows the last one)."""

    interrupted = False

    def __enter__(self) -> Finishing:
        self._restore = sigterm_as_interrupt()
        self._held = Deferred().__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._held.__exit__(*exc)
        try:
            self._held.deliver()
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            self._restore()


def sigterm_as_interrupt() -> Callable[[], object]:
    """SIGTERM stops a suite or sweep as Ctrl-C does (main thread only); returns the restorer."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.getsignal(signal.SIGTERM)

    def handler(signum, frame):
        note(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)
