"""The network's thread count chosen from its own measured times (thread_choice.ThreadChooser)."""
from __future__ import annotations

import numpy as np
import pytest

from croprow_perception.segmentation.thread_choice import ThreadChooser

pytestmark = [pytest.mark.unit]

IDLE = {1: 18.4, 2: 14.0}  # ms a pass on an idle 2-core machine, 1 and 2 threads (as croprow bench perception shows)


def _run(chooser: ThreadChooser, ms_of, passes: int) -> np.ndarray:
    """The count each of ``passes`` passes ran with, pass i taking ``ms_of(threads, i)``."""
    used = []
    for i in range(passes):
        n = chooser.threads()
        used.append(n)
        chooser.record(ms_of(n, i))
    return np.array(used)


def _trial_starts(used: np.ndarray, count: int) -> np.ndarray:
    runs = np.flatnonzero(used == count)
    return runs[np.diff(runs, prepend=-10) > 1]


def test_an_idle_machine_keeps_two_threads_and_tries_one_ever_more_rarely():
    rng = np.random.default_rng(0)
    used = _run(ThreadChooser(2), lambda n, i: IDLE[n] * rng.uniform(0.95, 1.1), 20000)
    starts = _trial_starts(used, 1)
    assert np.sum(used == 1) == 8 * len(starts)
    waits_ms = np.diff(starts, prepend=0) * 14.0 * 1.025  # the first after 2 s of the network's time, then 4, 8 …
    assert np.allclose(waits_ms[:6], [2000, 4000, 8000, 16000, 32000, 32000], rtol=0.05)
    assert np.mean(used == 1) < 0.01


def test_a_busy_machine_goes_to_one_thread_at_the_first_trial_and_back_when_the_load_ends():
    busy = {1: 30.0, 2: 500.0}  # two other processes on the two cores: a thread is often off its core
    used = _run(ThreadChooser(2), lambda n, i: (busy if i < 3000 else IDLE)[n], 12000)
    assert (used[:5] == 2).all() and (used[12:3000] == 1).mean() > 0.97
    back = 3000 + int(np.argmax(used[3000:] == 2))
    assert back - 3000 < 32000 / 18.4 and (used[back:back + 150] == 2).all()


def test_a_trial_that_stalls_ends_at_its_first_counted_pass():
    busy = {1: 30.0, 2: 500.0}
    used = _run(ThreadChooser(2), lambda n, i: busy[n], 20000)
    starts = _trial_starts(used[20:], 2)  # on one thread from the first trial on: the trials of two after it
    lengths = [int(np.argmax(used[20 + a:] == 1)) for a in starts]
    assert len(starts) > 5 and set(lengths) == {2}  # the set-up pass and one counted pass, not eight


def test_stalls_count_the_time_they_take():
    # one busy process: two threads 12 ms a pass but ≈ 140 ms in one pass of six, one thread 17 ms
    stalls = lambda n, i: 17.0 if n == 1 else (140.0 if i % 6 == 0 else 12.0)  # noqa: E731
    used = _run(ThreadChooser(2), stalls, 3000)
    assert (used[300:] == 1).mean() > 0.97


def test_a_load_after_a_long_calm_is_answered_without_waiting_for_the_next_trial():
    onset = 20000  # by then the wait between trials is at its longest
    used = _run(ThreadChooser(2), lambda n, i: (IDLE if i < onset else {1: 30.0, 2: 500.0})[n], onset + 100)
    assert (used[onset + 12:onset + 60] == 1).all()  # (then a trial of two after 2 s on one, as after any switch)


def test_the_first_pass_of_a_trial_does_not_count():
    first_fast = lambda n, i: {1: 0.1 if i == 100 else 30.0, 2: 20.0}[n]  # noqa: E731
    used = _run(ThreadChooser(2), first_fast, 300)
    assert (used[100:108] == 1).all() and (used[108:] == 2).all()
    first_slow = lambda n, i: {1: 500.0 if i == 100 else 10.0, 2: 20.0}[n]  # noqa: E731
    assert (_run(ThreadChooser(2), first_slow, 300)[108:200] == 1).all()


def test_one_configured_thread_is_never_changed():
    assert set(_run(ThreadChooser(1), lambda n, i: 50.0 if n == 1 else 1.0, 3000)) == {1}


@pytest.mark.parametrize("kw", [dict(most=0), dict(most=2, trial=1), dict(most=2, every_ms=0),
                                dict(most=2, margin=0), dict(most=2, margin=1.5), dict(most=2, longest_ms=10),
                                dict(most=2, abort=1.0)])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ValueError, match="ThreadChooser needs"):
        ThreadChooser(**kw)


def test_the_detector_runs_each_pass_with_the_chosen_count_on_the_thread_that_runs_it():
    import threading

    import torch

    from croprow_perception.detector import CropRowDetector, DetectorConfig

    fixed = CropRowDetector(DetectorConfig(threads=2))
    adaptive = CropRowDetector(DetectorConfig(threads=2, adaptive_threads=True))
    assert fixed.thread_chooser is None and adaptive.thread_chooser.most == 2
    # a chooser that tries one thread after two passes: the third and fourth run on one
    adaptive.thread_chooser = ThreadChooser(2, every_ms=1e-3, trial=2, longest_ms=1e-3)
    x = adaptive.prepare(np.random.default_rng(0).integers(0, 255, (360, 640, 3), dtype=np.uint8))
    seen = []

    def worker():  # as the node's network stage: not the thread that made the detector
        for _ in range(4):
            want = adaptive.thread_chooser.threads()
            prob = adaptive.infer(x)
            seen.append((want, torch.get_num_threads()))
        seen.append(np.abs(prob - fixed.infer(x)).max())

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen[:2] == [(2, 2), (2, 2)] and seen[2] == (1, 1)
    assert seen[4] < 1e-5  # the same probabilities with either count
