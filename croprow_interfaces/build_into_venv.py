"""Build croprow_interfaces with plain CMake into the Python environment that runs this script (a venv with
the ros-jazzy-* wheels): ``.venv/bin/python croprow_interfaces/build_into_venv.py``. ``make setup`` runs it.

The wheels' exported ``*rosidl_generator_pyExport.cmake`` files name the Python and numpy include paths of
the machine the wheels were built on (``/opt/python/cp3XX-cp3XX/...``); a package that generates Python
bindings against them fails to compile, so those paths are first replaced by this interpreter's. On apt ROS,
``colcon build`` builds the package as usual and needs none of this.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
INCLUDES = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')


def fix_python_exports(prefix: Path) -> list[Path]:
    """Point the include directories of every installed ``*rosidl_generator_pyExport.cmake`` that names a
    missing directory at this interpreter's Python and numpy headers; returns the files changed."""
    import numpy

    here = [sysconfig.get_paths()["include"], numpy.get_include()]
    if not Path(here[0], "Python.h").is_file():
        v = f"{sys.version_info.major}.{sys.version_info.minor}"
        sys.exit(f"croprow: this Python's headers are missing ({here[0]}/Python.h): install them "
                 f"(apt install python{v}-dev)")
    changed = []
    for f in sorted(prefix.glob("share/*/cmake/*rosidl_generator_pyExport.cmake")):
        text = f.read_text()

        def local(m: re.Match) -> str:
            dirs = [d for d in m.group(2).split(";") if d]
            if all(Path(d).is_dir() for d in dirs):
                return m.group(0)
            return m.group(1) + ";".join(here) + m.group(3)

        new = INCLUDES.sub(local, text)
        if new != text:
            f.write_text(new)
            changed.append(f)
    return changed


def build(prefix: Path, build_dir: Path, jobs: int) -> None:
    if shutil.which("cmake") is None:
        sys.exit("croprow: cmake not found: install CMake >= 3.16 and a C/C++ compiler (apt install cmake g++)")
    env = dict(os.environ, PATH=f"{prefix / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("AMENT_PREFIX_PATH", None)  # build against this environment's ROS only, not a sourced one
    env.pop("CMAKE_PREFIX_PATH", None)
    configure = ["cmake", "-S", str(HERE), "-B", str(build_dir), f"-DCMAKE_PREFIX_PATH={prefix}",
                 f"-DCMAKE_INSTALL_PREFIX={prefix}", f"-DPython3_EXECUTABLE={sys.executable}",
                 "-DCMAKE_BUILD_TYPE=Release", "-DBUILD_TESTING=OFF"]
    for cmd in (configure, ["cmake", "--build", str(build_dir), "--parallel", str(jobs)],
                ["cmake", "--install", str(build_dir)]):
        subprocess.run(cmd, check=True, env=env)


def check(prefix: Path) -> None:
    """Import the messages in a fresh interpreter, as a user of the environment would (nothing sourced)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "_ROS_WHEELS"))}
    code = ("import croprow_interfaces.msg as m, croprow_interfaces.action as a; "
            "m.CropRowLine(); a.FollowRow.Goal(); print(m.CropRowLine.__module__)")
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=prefix)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build-dir", type=Path, help="CMake build folder (default: build/croprow_interfaces/VENV, "
                                                   "ignored by git; one per venv, as CMake caches the interpreter)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--fix-only", action="store_true", help="only fix the wheels' exported include paths")
    args = ap.parse_args()
    prefix = Path(sys.prefix)
    if prefix == Path(sys.base_prefix):
        sys.exit("croprow: build_into_venv.py installs into the running Python's prefix: run it with a venv's python")
    t0 = time.monotonic()
    for f in fix_python_exports(prefix):
        print(f"fixed include paths: {f.relative_to(prefix)}")
    if args.fix_only:
        return
    build_dir = args.build_dir or HERE.parent / "build" / "croprow_interfaces" / prefix.name
    build(prefix, build_dir.resolve(), args.jobs)
    check(prefix)
    print(f"croprow_interfaces built into {prefix} in {time.monotonic() - t0:.1f} s")


if __name__ == "__main__":
    main()
