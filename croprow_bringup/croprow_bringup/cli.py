"""The single ``croprow`` command: every installed package's verbs (see ``plugins``), one error line."""
from __future__ import annotations

import argparse
import os
import sys

from croprow_msgs_py.errors import CroprowError
from croprow_msgs_py.plugins import HelpFormatter, Verbs, examples, register_verbs

from .dds import MALLOC_TUNABLES  # glibc's default malloc slowed torch up to 9x here


def _reexec_with_tuned_malloc(argv: list[str]) -> None:
    """GLIBC_TUNABLES only act at process start, so restart once with them set (Linux only)."""
    if sys.platform.startswith("linux") and "GLIBC_TUNABLES" not in os.environ \
            and not os.environ.get("CROPROW_NO_REEXEC"):
        env = dict(os.environ, GLIBC_TUNABLES=MALLOC_TUNABLES)
        os.execve(sys.executable, [sys.executable, "-m", "croprow_bringup.cli", *argv], env)


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one ``croprow: …`` line too (sub-command parsers inherit it, and the
    formatter that keeps their example lines)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        print(f"croprow: {message} (see '{self.prog} --help')", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="croprow", description="Camera-only crop-row following for ROS 2 Jazzy. "
                                                 "'croprow VERB --help' shows a verb's flags and examples.",
                     epilog=examples("croprow demo", "croprow launch sim --view", "croprow launch robot --armed"))
    verbs = Verbs(parser.add_subparsers(dest="verb", required=True, metavar="VERB"))
    if not register_verbs(verbs):
        raise CroprowError("no croprow verbs are installed: run 'make setup' (or pip install -e .) first")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one verb; any croprow error becomes one ``croprow: …`` line and exit code 2."""
    argv = sys.argv[1:] if argv is None else argv
    _reexec_with_tuned_malloc(argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # everything after --ros-args goes to the nodes untouched
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i + 1:]
    try:
        args = build_parser().parse_args(argv)
        args.ros_args = ros_args
        return int(args.func(args) or 0)
    except CroprowError as exc:
        print(f"croprow: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
