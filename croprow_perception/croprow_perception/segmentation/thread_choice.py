"""How many CPU threads the network gets: the configured count, or one, whichever the frames show faster.

Why: torch splits each layer among its threads and waits for the slowest at the layer's end. On an idle
2-core machine two threads are the faster, but when other processes keep the cores busy one of the two is
often off its core and every layer waits for it, and one thread is then the faster, often by far
(``croprow bench perception`` times both). No count is right for every machine, and a robot's load changes as its other
nodes work, so the count is chosen from the network's own measured times, as it runs.

Plain Python, no torch: the caller applies ``threads()`` before each pass and reports its time.
"""
from __future__ import annotations

from collections import deque
from statistics import fmean


class ThreadChooser:
    """Keeps the count whose recent passes took less time on average; now and then tries the other.

    Means, not medians: on a machine with another busy process the network on two threads takes its idle time on
    most passes and ten times that when a thread is off its core — the stalls are the cost. After every
    ``every_ms`` of the network's time (so trials come by the clock's share the network uses, not by passes: at
    500 ms a pass, 100 passes would be 50 s of stalls before the first trial) it runs ``trial`` passes with the
    other count (1 or ``most``; the first discarded: a count's first pass sets its threads up) and switches when
    their mean is under ``margin`` × the mean of the current count's last 2·``trial`` passes. A trial that does
    not switch doubles the wait before the next (up to ``longest_ms``) and leaves its mean: once the current count
    runs slower than the other did by the margin — the machine's load changed — the next trial starts at once,
    however long the wait. A trial ends early, as one that failed, at a counted pass over ``abort`` × the current
    mean: on one thread beside two busy processes (30 ms a pass) a trial of two took 500 ms a pass, 4 s for eight
    — a stalled line each time — where two passes tell.
    """

    def __init__(self, most: int, every_ms: float = 2000.0, trial: int = 8, margin: float = 0.85,
                 longest_ms: float = 32000.0, abort: float = 2.0) -> None:
        if (most < 1 or trial < 2 or not every_ms > 0 or not 0 < margin <= 1 or not longest_ms >= every_ms
                or not abort > 1):
            raise ValueError(f"ThreadChooser needs most >= 1, trial >= 2, every_ms > 0, 0 < margin <= 1, "
                             f"longest_ms >= every_ms and abort > 1, got most={most}, every_ms={every_ms}, "
                             f"trial={trial}, margin={margin}, longest_ms={longest_ms}, abort={abort}")
        self.most = most
        self.every_ms, self.trial, self.margin, self.longest_ms = every_ms, trial, margin, longest_ms
        self.abort = abort
        self.current = most
        self._wait_ms = every_ms
        self._since_ms = 0.0
        self._recent: deque[float] = deque(maxlen=2 * trial)
        self._trying: int | None = None
        self._trial_ms: list[float] = []
        self._other_ms: float | None = None  # the other count's mean at its last trial (or before a switch)

    def threads(self) -> int:
        """The count for the next pass."""
        return self._trying if self._trying is not None else self.current

    def record(self, ms: float) -> None:
        """The time of the pass just run with ``threads()``."""
        if self._trying is None:
            self._recent.append(ms)
            self._since_ms += ms
            if self.most > 1 and len(self._recent) >= self.trial and (
                    self._since_ms >= self._wait_ms
                    or (self._other_ms is not None and self.margin * fmean(self._recent) > self._other_ms)):
                self._trying = 1 if self.current == self.most else self.most
                self._trial_ms = []
            return
        self._trial_ms.append(ms)
        now = fmean(self._recent)
        stalled = len(self._trial_ms) > 1 and ms > self.abort * now
        if len(self._trial_ms) < self.trial and not stalled:
            return
        tried = fmean(self._trial_ms[1:])
        if not stalled and tried < self.margin * now:
            self.current, self._other_ms = self._trying, now
            self._recent = deque(self._trial_ms[1:], maxlen=2 * self.trial)
            self._wait_ms = self.every_ms
        else:
            self._other_ms = tried
            self._wait_ms = min(2 * self._wait_ms, self.longest_ms)
        self._trying = None
        self._since_ms = 0.0
