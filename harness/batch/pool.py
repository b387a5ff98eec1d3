"""One process pool for suites and sweeps: jobs run in worker processes, with one stop event.

Workers leave Ctrl-C to the parent between runs (a run catches it itself, see
:mod:`helicosim.harness.engine.loop`); they end with the parent (:mod:`.lifeline`). On Ctrl-C
in the parent, SIGTERM (see :func:`~helicosim.harness.engine.lifeline.sigterm_as_interrupt`) or a run that reports it was
interrupted, the parent sets the stop event: runs in flight see it within a few milliseconds
(64 steps of the Python loop, a chunk of the C loop) and end with their partial records, jobs
not started are cancelled (or return None at once), and a worker still busy after a second
(stuck in an FMU) is ended.

Each job's future puts itself on a queue as it ends, and the parent takes them from there one
at a time: ``concurrent.futures.wait()`` would walk every pending future for each one that
ends (quadratic in the number of jobs: 7 s of the parent's CPU for 4,000 jobs).

While the pool runs, the parent's Python handlers of SIGINT and SIGTERM (Ctrl-C's
KeyboardInterrupt, :func:`~helicosim.harness.engine.lifeline.sigterm_as_interrupt`) are deferred to the points between two waits
(at most :data:`POLL` s apart): raised at any other point, the exception could land inside
:mod:`concurrent.futures` while it holds a lock (``wait()`` takes every future's lock in turn)
and leave it held; the pool's manager thread would then wait for it forever, and the
interpreter, which joins that thread at exit, with it. A signal during the stop is no news.
"""

from __future__ import annotations

import gc
import importlib
import multiprocessing
import multiprocessing.util
import queue
import signal
import sys
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Any

from helicosim.harness.engine import heap, lifeline, loop, reuse

_STOP = None  # in a worker: the parent's stop event

#: the longest the parent waits for the workers before it looks for a deferred signal [s]
POLL = 0.1


class PoolInterrupted(Exception):
    """The pool was stopped; ``results`` are those of the runs in flight that ended then."""

    def __init__(self, results: list):
        super().__init__("interrupted")
        self.results = results


def stopped() -> bool:
    """In a worker: whether the parent has set the stop event."""
    return _STOP is not None and _STOP.is_set()


def _worker_init(stop, preload: tuple[str, ...], setup: Callable | None, setup_args: tuple) -> None:
    global _STOP
    _STOP = loop.EXTERNAL_STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a forked worker would keep the parent's deferring handler: SIGTERM (the pool's
    # terminate) ends a worker between runs; a run catches it itself
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # the process that made the pool (not the OS parent: a forkserver starts the workers);
    # Process.ident is its process id
    parent = multiprocessing.parent_process()
    lifeline.die_with_parent(parent.ident if parent is not None else None)
    heap.keep_freed_memory()  # one run after another: each reuses the pages the one before freed
    # a worker ends with os._exit, past the atexit handlers: its kept instances and their
    # unpacked folders go with multiprocessing's finalizers, which run before it
    multiprocessing.util.Finalize(None, reuse.free_all, exitpriority=10)
    # what a job needs after its run (Parquet for baselines) is imported now, so that a job
    # whose results are written returns them at once
    for name in preload:
        importlib.import_module(name)
    if setup is not None:
        setup(*setup_args)
    # what the worker holds now stays: its modules, the job's setup and, in a forked worker,
    # the parent's objects. The cyclic collector leaves it alone (a full collection walked it
    # about every 128 runs, 30 ms of the worker's CPU) and so does not write to the pages a
    # fork shares with the parent (copy-on-write)
    gc.freeze()


def _call(fn: Callable, item: Any) -> Any:
    if stopped():
        return None  # the pool was stopped before this job started
    return fn(item)


def fork_is_safe() -> bool:
    """Fork where there is one and this process runs no other thread (a fork copies only the
    calling thread, and a lock another thread holds would stay locked in the child)."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def run_pool(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    workers: int,
    done: Callable[[Any], None],
    *,
    fork: bool = False,
    preload: tuple[str, ...] = (),
    setup: Callable | None = None,
    setup_args: tuple = (),
) -> None:
    """``fn(item)`` for every item in ``workers`` processes (``fn``, ``setup`` and the items
    picklable); ``done(result)`` in the parent as each ends, in the order they end. Ctrl-C,
    ``done`` raising KeyboardInterrupt (a run that reports it was interrupted) or a result of
    None (a job the stop event skipped) stops the pool: then :class:`PoolInterrupted`
    carries the results not given to ``done`` of the runs that ended within a second."""
    ctx = get_context("fork" if fork else "spawn")
    stop = ctx.Event()
    with lifeline.Deferred() as signals:
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(stop, preload, setup, setup_args),
        )
        finished = False
        left: set[Future] = set()
        # each future puts itself here as it ends (from the pool's thread): the parent takes
        # them one at a time, where wait() would walk every pending future for each one
        ended: queue.SimpleQueue[Future] = queue.SimpleQueue()
        try:
            for item in items:
                fut = pool.submit(_call, fn, item)
                left.add(fut)
                fut.add_done_callback(ended.put)
            while left:
                try:
                    one: Future | None = ended.get(timeout=POLL)
                except queue.Empty:
                    one = None
                signals.deliver()  # Ctrl-C or SIGTERM meanwhile: KeyboardInterrupt here
                if one is None:
                    continue
                left.discard(one)
                r = one.result()
                if r is None:
                    raise KeyboardInterrupt
                done(r)
            finished = True
        except KeyboardInterrupt:
            stop.set()
            raise PoolInterrupted(_stop(pool, left)) from None
        finally:
            # done: wait for the idle workers to exit (one still starting up would otherwise
            # find the pool's semaphores gone with its parent and print a traceback)
            pool.shutdown(wait=finished, cancel_futures=True)
        try:
            signals.deliver()  # a signal during that last wait
        except KeyboardInterrupt:
            raise PoolInterrupted([]) from None


def _stop(pool: ProcessPoolExecutor, left: set[Future]) -> list:
    """Cancel what has not started; wait at most 1 s for the runs in flight; end a worker
    still busy then. Returns the results of those that ended."""
    for fut in left:
        fut.cancel()
    workers = list(getattr(pool, "_processes", {}).values())  # no public handle on the workers
    running = [f for f in left if not f.cancelled()]
    ended, not_done = wait(running, timeout=1.0)
    results = []
    for fut in ended:
        try:
            r = fut.result()
        except Exception:  # noqa: BLE001 - a worker that died has no result to keep
            continue
        if r is not None:
            results.append(r)
    if not_done:
        for proc in workers:
            if proc.is_alive():
                proc.kill()
    return results
