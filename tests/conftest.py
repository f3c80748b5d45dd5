"""Shared test set-up: DDS on loopback with the project's profile and a domain of our own."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"

from croprow_bringup.dds import graph_environment  # noqa: E402

_domain = int(os.environ.get("ROS_DOMAIN_ID") or 100 + os.getpid() % 100)
os.environ.update(graph_environment("loopback", _domain))
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def fixtures() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def python() -> str:
    return sys.executable
