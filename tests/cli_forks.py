"""Run many ``croprow`` invocations fast: import the command and every package's verbs once, then run each
argv in a forked child, as ``python -m croprow_bringup.cli ARGV`` would (its own process, its exit code and
stderr). JSON list of argv lists on stdin → JSON list of [exit code, stderr] on stdout. A fresh process per
invocation costs a few seconds of imports (torch); a fork of this one costs milliseconds."""
import json
import os
import signal
import sys
import tempfile
import traceback

os.environ["CROPROW_NO_REEXEC"] = "1"  # the malloc tunables are a speed matter; the errors are the same

from croprow_bringup.cli import build_parser, main  # noqa: E402

CHILD_TIMEOUT = 120  # s: a busy machine


def run(argv: list[str]) -> tuple[int, str]:
    with tempfile.TemporaryFile("w+") as err:
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                signal.alarm(CHILD_TIMEOUT)
                os.dup2(err.fileno(), 2)
                sys.stdout = open(os.devnull, "w")
                code = main(list(argv))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            except BaseException:
                traceback.print_exc()
            finally:
                sys.stderr.flush()
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        err.seek(0)
        return os.waitstatus_to_exitcode(status), err.read()


if __name__ == "__main__":
    build_parser()  # imports every verb's package before the first fork
    cases = json.load(sys.stdin)
    json.dump([run(argv) for argv in cases], sys.stdout)
