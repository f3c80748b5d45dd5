"""What the A/B scripts of this folder share: an older checkout's perception code loaded beside this
one's, and two callables timed interleaved call by call (the order alternating), so that a host whose
speed drifts slows both alike. Scripts in sub-folders put this folder on ``sys.path`` first."""
from __future__ import annotations

import importlib
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

PACKAGE = Path("croprow_perception") / "croprow_perception"


def base_package(root: Path, *modules: str) -> tuple:
    """The base checkout's perception package as ``base_perception`` (its modules import relatively) and
    the named modules of it. Always loaded so: numba's cache in the base checkout records the module
    name its kernels were compiled under and must find it again."""
    pkg = root / PACKAGE
    spec = importlib.util.spec_from_file_location("base_perception", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["base_perception"] = mod
    spec.loader.exec_module(mod)
    return tuple(importlib.import_module(f"base_perception.{m}") for m in modules)


def interleaved_ms(fa, fb, n: int, warm: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """ms per call of ``fa`` and ``fb``, ``n`` calls each, called in turn (the order alternating)."""
    ta, tb = [], []
    for _ in range(warm):
        fa(), fb()
    for i in range(n):
        for f, t in ((fa, ta), (fb, tb)) if i % 2 else ((fb, tb), (fa, ta)):
            t0 = time.perf_counter()
            f()
            t.append((time.perf_counter() - t0) * 1000)
    return np.array(ta), np.array(tb)
