"""Environment for the graph's processes: FastDDS profile, domain, malloc tunables."""
from __future__ import annotations

import os
import shlex
from pathlib import Path

from croprow_msgs_py.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parent / "config"
PROFILES = {"loopback": CONFIG_DIR / "fastdds_loopback.xml", "network": CONFIG_DIR / "fastdds_network.xml"}
# glibc's default malloc made torch up to 9x slower on these VMs; the Makefile reads the same file
MALLOC_TUNABLES = (CONFIG_DIR / "malloc.tunables").read_text().strip()
# what graph_environment sets for DDS (the domain id aside)
CROPROW_DDS_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION",
                         "ROS_AUTOMATIC_DISCOVERY_RANGE")


def graph_environment(dds: str = "loopback", domain_id: int | None = None, base: dict | None = None) -> dict:
    """Environment for a croprow process: the chosen FastDDS profile ('loopback', 'network' or
    'system' = leave DDS settings alone), RMW_IMPLEMENTATION and the malloc tunables."""
    env = dict(os.environ if base is None else base)
    if dds != "system":
        if dds not in PROFILES:
            raise ConfigError(f"unknown DDS profile {dds!r} (loopback, network or system)")
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILES[dds])
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILES[dds])
        env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        if dds == "loopback":
            env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("GLIBC_TUNABLES", MALLOC_TUNABLES)
    return env


def export_lines(dds: str = "loopback", shell: str = "sh") -> list[str]:
    """Shell lines giving another process (a camera driver) the DDS settings croprow's nodes run with.

    Measured (``croprow bench graph --publisher outside``): a driver on stock FastDDS settings has a
    512 KB shared-memory segment, so 2.7 MB raw 1280x720 frames go as UDP fragments and ≈ 2/3 of
    them are lost; with this profile all arrive.
    """
    env = graph_environment(dds, base={})
    keys = [k for k in CROPROW_DDS_VARIABLES if k in env]
    if shell == "fish":
        return [f"set -gx {k} {shlex.quote(env[k])}" for k in keys]
    return [f"export {k}={shlex.quote(env[k])}" for k in keys]
