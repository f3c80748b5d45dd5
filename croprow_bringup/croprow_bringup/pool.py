"""Field trials in worker processes, each with its own fast loop (``fastloop.FastLoop``: a detector loaded
once per worker, a renderer per field); results come back in the order of the tasks whoever ran them."""
from __future__ import annotations

import multiprocessing as mp
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator

_LOOP = None  # the worker's FastLoop


def _init(threads: int) -> None:
    global _LOOP
    from .fastloop import FastLoop

    _LOOP = FastLoop(threads=threads)


def _run(job: tuple[Callable, object]):
    fn, task = job
    return fn(_LOOP, task)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))


def run_tasks(fn: Callable, tasks: Iterable, workers: int = 0) -> Iterator:
    """``fn(loop, task)`` for each task, yielded in order; ``workers`` processes (0 = one per core; 1 = in
    this process). ``fn`` must be a module-level function (it is pickled to the workers)."""
    workers = workers or default_workers()
    if workers == 1:
        _init(1)
        for task in tasks:
            yield fn(_LOOP, task)
        return
    # spawn: a forked torch (OpenMP) or GL context is not safe to use in the child. A window of tasks in
    # flight (not Pool.imap, which takes the whole iterable at once): ``tasks`` may be endless, the caller
    # stops when it has enough (leaving the generator ends the pool)
    with mp.get_context("spawn").Pool(workers, initializer=_init, initargs=(1,)) as pool:
        pending = deque()
        it = iter(tasks)
        for task in it:
            pending.append(pool.apply_async(_run, ((fn, task),)))
            if len(pending) >= 2 * workers:
                yield pending.popleft().get()
        while pending:
            yield pending.popleft().get()
