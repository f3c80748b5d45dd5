"""Field trials over a Ray cluster (``--cluster ADDRESS``): one actor per worker, each with its own fast loop,
results handed back in task order like ``pool.run_tasks``. Ray is optional (``pip install ray``); the
same seeds give the same results here as in local worker processes (a field depends on its task only)."""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator

from croprow_msgs_py.errors import ConfigError


def _ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--cluster needs Ray: pip install 'ray>=2.9' (on every machine of the cluster)") from None
    return ray


def run_tasks_on_cluster(address: str, fn: Callable, tasks: Iterable, workers: int = 0) -> Iterator:
    """``fn(loop, task)`` for each task on the Ray cluster at ``address`` ('local': start one here), on
    ``workers`` actors (0 = one per CPU the cluster has), yielded in order."""
    ray = _ray()

    @ray.remote(num_cpus=1)
    class Worker:
        def __init__(self) -> None:
            from .fastloop import FastLoop

            self.loop = FastLoop(threads=1)

        def run(self, f, task):
            return f(self.loop, task)

    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address == "local" else address, include_dashboard=False,
                 log_to_driver=False, **({"num_cpus": workers} if address == "local" and workers else {}))
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        actors = [Worker.remote() for _ in range(n)]
        pending: deque = deque()
        k = 0
        for task in tasks:
            pending.append(actors[k % n].run.remote(fn, task))
            k += 1
            if len(pending) >= 2 * n:
                yield ray.get(pending.popleft())
        while pending:
            yield ray.get(pending.popleft())
    finally:
        if started:
            ray.shutdown()
