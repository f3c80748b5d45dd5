"""colcon (ament_python) build of croprow_sim for robots with ROS 2 Jazzy from apt; pip users use ../pyproject.toml."""
from setuptools import find_packages, setup

package_name = "croprow_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    package_data={package_name: ["models/*.pt", "config/*.xml", "scenarios/*.yaml"]},
    include_package_data=True,
    install_requires=["setuptools"],
    zip_safe=False,
    license="Apache-2.0",
    entry_points={"console_scripts": ["croprow_sim_node = croprow_sim.node:main"]},
)
