"""The single ``croprow`` command: every user-facing verb of the stack."""
from __future__ import annotations

import argparse
import os
import sys

# glibc's default malloc made torch slow down by up to 9x on these machines; these settings fix it.
MALLOC_TUNABLES = ("glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=4294967296:"
                   "glibc.malloc.top_pad=268435456")


def tuned_environment(env: dict | None = None) -> dict:
    """A copy of the environment with the malloc tunables set (unless the user set their own)."""
    env = dict(os.environ if env is None else env)
    env.setdefault("GLIBC_TUNABLES", MALLOC_TUNABLES)
    return env


def _reexec_with_tuned_malloc(argv: list[str]) -> None:
    """GLIBC_TUNABLES only act at process start, so restart once with them set (Linux only)."""
    if sys.platform.startswith("linux") and "GLIBC_TUNABLES" not in os.environ \
            and not os.environ.get("CROPROW_NO_REEXEC"):
        os.execve(sys.executable, [sys.executable, "-m", "croprow_msgs_py.cli", *argv], tuned_environment())


def build_parser() -> argparse.ArgumentParser:
    from croprow_perception import commands as perception_commands

    parser = argparse.ArgumentParser(prog="croprow", description="Camera-only crop-row following for ROS 2 Jazzy.")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    bench = sub.add_parser("bench", help="benchmarks that print figures").add_subparsers(
        dest="bench", required=True, metavar="WHAT")
    perception_commands.register(sub, bench)
    for module in ("croprow_msgs_py.commands", "croprow_control.commands", "croprow_sim.commands"):
        try:
            mod = __import__(module, fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        mod.register(sub, bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    _reexec_with_tuned_malloc(argv)
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
