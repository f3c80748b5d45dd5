"""The single ``croprow`` command: every user-facing verb of the stack."""
from __future__ import annotations

import argparse
import os
import sys

from croprow_msgs_py.dds import MALLOC_TUNABLES  # glibc's default malloc slowed torch up to 9x here


def _reexec_with_tuned_malloc(argv: list[str]) -> None:
    """GLIBC_TUNABLES only act at process start, so restart once with them set (Linux only)."""
    if sys.platform.startswith("linux") and "GLIBC_TUNABLES" not in os.environ \
            and not os.environ.get("CROPROW_NO_REEXEC"):
        env = dict(os.environ, GLIBC_TUNABLES=MALLOC_TUNABLES)
        os.execve(sys.executable, [sys.executable, "-m", "croprow_msgs_py.cli", *argv], env)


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
    ros_args: list[str] = []
    if "--ros-args" in argv:  # everything after --ros-args goes to the nodes untouched
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i + 1:]
    args = build_parser().parse_args(argv)
    args.ros_args = ros_args
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
