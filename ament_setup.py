"""Shared colcon (ament_python) setup of the five ROS packages; each package's setup.py calls it.

pip users install everything with ../pyproject.toml instead; this is for robots with ROS 2 from apt.
"""
from __future__ import annotations

from glob import glob

from setuptools import find_packages, setup


def setup_package(name: str, description: str, scripts: dict[str, str], plugins: dict[str, list[str]] | None = None,
                  data_files: dict[str, str] | None = None) -> None:
    """setup() for package folder ``name`` with console ``scripts`` (script name → module:function, what
    ``ros2 run`` finds), croprow ``plugins`` (entry-point group → ["name = target", …], see
    croprow_msgs_py/plugins.py) and ``data_files`` (folder under share/NAME → glob of files, relative
    to the package folder: launch and parameter files, as ``ros2 launch`` finds them)."""
    extra = [(f"share/{name}/{folder}", sorted(glob(pattern))) for folder, pattern in (data_files or {}).items()]
    setup(
        name=name,
        version="0.1.0",
        description=description,
        packages=find_packages(exclude=["test"]),
        data_files=[
            ("share/ament_index/resource_index/packages", ["resource/" + name]),
            ("share/" + name, ["package.xml"]),
            *extra,
        ],
        package_data={name: ["models/*.pt", "models/*.md", "config/*.xml", "config/*.tunables", "scenarios/*.yaml",
                                    "scenarios/endurance/*.yaml"]},
        include_package_data=True,
        install_requires=["setuptools"],
        zip_safe=False,
        license="Apache-2.0",
        entry_points={"console_scripts": [f"{k} = {v}" for k, v in scripts.items()], **(plugins or {})},
    )
