"""Package boundaries, checked on the source: dependencies point one way, algorithms import no ROS,
and every package.xml lists exactly what its code imports."""
import ast
import re
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
# The package layout: what each package holds, and which croprow packages it may import. The contract
# depends on none of ours; the packages of one domain each depend on the contract only; the tools built
# on every package (the command, launcher, live view, DDS profiles, bag tools, the closed-loop
# experiments and graph benchmarks) are croprow_bringup's, and nothing imports them.
LAYOUT = {
    # package: (what it holds, the croprow packages it may import)
    "croprow_msgs_py": ("the graph contract: topic names, QoS, the line model and message, image conversion, stamps, "
                        "diagnostics keys, errors, the parameter mechanism, the node runner, the verb and node "
                        "plug-in interface, bag files, the in-process probe", set()),
    "croprow_perception": ("row detection (network, TSM, ground geometry), training, evaluation, its node; "
                           "sub-packages in PERCEPTION_SUBPACKAGES", {"croprow_msgs_py"}),
    "croprow_control": ("the steering law, the row-end mission, its node", {"croprow_msgs_py"}),
    "croprow_sim": ("the MuJoCo field simulator, its node, the experiments' metrics", {"croprow_msgs_py"}),
    "croprow_bringup": ("the croprow command, launcher, lifecycle manager, live view, DDS profiles, topic, parameter "
                        "and bag tools, closed-loop experiments, graph benchmarks",
                        {"croprow_msgs_py", "croprow_perception", "croprow_control", "croprow_sim"}),
}
# ROS interface packages (.msg/.action, ament_cmake): imported like sensor_msgs, by any package
INTERFACE_PACKAGES = {
    "croprow_interfaces": "the crop-row line with its ground curve and row end, the mission state, "
                          "the FollowRow action",
}
PACKAGES = tuple(LAYOUT)
ALLOWED = {pkg: allowed for pkg, (_, allowed) in LAYOUT.items()}
ROS_MODULES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "sensor_msgs", "geometry_msgs", "nav_msgs",
               "diagnostic_msgs", "rosgraph_msgs", "std_srvs", "std_msgs", "visualization_msgs", "lifecycle_msgs",
               *INTERFACE_PACKAGES}
# the thin adapters and graph tools: the only modules that may import ROS (dotted paths inside the package)
ROS_ADAPTERS = {
    "croprow_msgs_py": {"diagnostics", "image_conv", "line_msg", "mission_msg", "node_main", "params", "probe", "qos",
                        "stamps"},
    "croprow_perception": {"ros.node", "ros.bag_detect", "ros.bag_bench", "ros.calibrate_io"},
    "croprow_control": {"node"},
    "croprow_sim": {"node"},
    "croprow_bringup": {"bag_replay", "bag_tools", "camera_standin", "experiment", "field_experiment", "graph_bench",
                        "lifecycle_manager", "param_files", "param_tool", "soak", "topic_tool", "view"},
}
# croprow_perception by domain: sub-package → what it holds (beside them: detector.py, the pipeline, and
# commands.py, the verbs; models/ and manifests/ are package data)
PERCEPTION_SUBPACKAGES = {
    "segmentation": "the network, its input (colour checks, compiled input loops), checkpoints, data, training, adapt",
    "rowline": "mask → central row line: the Triangle Scan, tracking, the row end, the per-frame stream, the overlay",
    "ground": "pixels ↔ ground plane, the row's ground curve, the mount's calibration",
    "evaluation": "metrics, ground truth, eval, robustness and its corruptions, benchmarks, synthetic frames",
    "ros": "the node and the tools that read or write ROS messages: calibrate, bag detect and its benchmark",
}
# perception's sub-packages that hold the algorithms: no ROS import anywhere in them
ALGORITHM_SUBPACKAGES = {"segmentation", "rowline", "ground"}
# packages whose nodes a package starts by name (entry points) without importing them
STARTS_NODES_OF = {"croprow_bringup": {"croprow_control"}}
# python modules → rosdep key ("pip:NAME" for dependencies without a rosdep key)
PYTHON_DEPS = {"numpy": "python3-numpy", "cv2": "python3-opencv", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "PIL": "python3-pil",
               "torch": "pip:torch", "mujoco": "pip:mujoco", "rosbags": "pip:rosbags",
               "foxglove": "pip:foxglove-sdk", "numba": "python3-numba", "ray": "pip:ray"}


def imports_of(path: Path) -> set[str]:
    """Top-level modules a file imports, anywhere in it (function-level imports too)."""
    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Import):
            out |= {a.name.split(".")[0] for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0:
            out.add(n.module.split(".")[0])
    return out


def modules(pkg: str):
    for f in sorted((ROOT / pkg / pkg).rglob("*.py")):
        yield f, imports_of(f)


def dotted(pkg: str, f: Path) -> str:
    """A module's name inside its package: ``ros.node`` for croprow_perception/ros/node.py."""
    return ".".join(f.relative_to(ROOT / pkg / pkg).with_suffix("").parts)


def test_every_package_folder_is_in_the_layout():
    folders = {p.parent.name for p in ROOT.glob("croprow_*/package.xml")}
    named = set(LAYOUT) | set(INTERFACE_PACKAGES)
    assert folders == named, f"package folders {sorted(folders)} but the layout names {sorted(named)}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_dependencies_point_one_way(pkg):
    for f, imps in modules(pkg):
        ours = {m for m in imps if m.startswith("croprow_")} - {pkg} - set(INTERFACE_PACKAGES)
        assert ours <= ALLOWED[pkg], f"{f.relative_to(ROOT)} imports {sorted(ours - ALLOWED[pkg])}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_algorithms_import_no_ros(pkg):
    for f, imps in modules(pkg):
        if dotted(pkg, f) in ROS_ADAPTERS[pkg] or f.stem == "__init__":
            continue
        assert not imps & ROS_MODULES, f"{f.relative_to(ROOT)} is an algorithm module but imports {imps & ROS_MODULES}"


def test_ros_adapters_name_modules_that_exist():
    for pkg, names in ROS_ADAPTERS.items():
        present = {dotted(pkg, f) for f, _ in modules(pkg)}
        assert names <= present, f"{pkg}: ROS_ADAPTERS names {sorted(names - present)}, which are not modules"


def test_perception_sub_packages_are_the_agreed_ones():
    """croprow_perception's folders are its domains (plus the package data), each a package; its top holds
    only the pipeline and the verbs."""
    top = ROOT / "croprow_perception" / "croprow_perception"
    folders = {d.name for d in top.iterdir() if d.is_dir() and d.name != "__pycache__"}
    assert folders == set(PERCEPTION_SUBPACKAGES) | {"models", "manifests"}
    assert all((top / sub / "__init__.py").is_file() for sub in PERCEPTION_SUBPACKAGES)
    assert {f.stem for f in top.glob("*.py")} == {"__init__", "detector", "commands"}
    assert not list(top.glob("*/*/*.py")), "sub-packages are one level deep"
    # a pip install (pyproject.toml names its packages) carries each of them
    listed = re.search(r"^packages = \[([^\]]*)\]", (ROOT / "pyproject.toml").read_text(), re.M | re.S).group(1)
    assert {f"croprow_perception.{sub}" for sub in PERCEPTION_SUBPACKAGES} <= set(re.findall(r'"([^"]+)"', listed))


@pytest.mark.parametrize("sub", sorted(ALGORITHM_SUBPACKAGES))
def test_perception_algorithm_sub_packages_import_no_ros(sub):
    for f, imps in modules("croprow_perception"):
        if dotted("croprow_perception", f).split(".")[0] == sub:
            assert not imps & ROS_MODULES, f"{f.relative_to(ROOT)} imports {sorted(imps & ROS_MODULES)}"
            assert dotted("croprow_perception", f) not in ROS_ADAPTERS["croprow_perception"]


def test_perception_ros_imports_are_in_its_ros_sub_package():
    assert {name.split(".")[0] for name in ROS_ADAPTERS["croprow_perception"]} == {"ros"}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_lists_what_the_code_imports(pkg):
    xml = (ROOT / pkg / "package.xml").read_text()
    declared = set(re.findall(r"<exec_depend>([^<]+)</exec_depend>", xml))
    declared |= {f"pip:{name}" for name in re.findall(r"<!-- pip: (\S+)", xml)}
    used = set(STARTS_NODES_OF.get(pkg, ()))
    # the launch files (share/<pkg>/launch) run under ros2 launch: launch, launch_ros
    launch_files = [(f, imports_of(f)) for f in sorted((ROOT / pkg / "launch").glob("*.py"))]
    for _, imps in [*modules(pkg), *launch_files]:
        for m in imps:
            if m in sys.stdlib_module_names or m == "__future__" or m == pkg:
                continue
            used.add(PYTHON_DEPS.get(m, m))
    assert used == declared, f"{pkg}/package.xml: missing {sorted(used - declared)}, unused {sorted(declared - used)}"


@pytest.mark.parametrize("pkg", sorted(INTERFACE_PACKAGES))
def test_interface_package_declares_what_it_generates(pkg):
    """Every .msg/.action file is generated, and the messages it uses are dependencies in both files."""
    folder = ROOT / pkg
    cmake, xml = (folder / "CMakeLists.txt").read_text(), (folder / "package.xml").read_text()
    files = sorted(str(f.relative_to(folder)) for f in folder.glob("*/*") if f.suffix in (".msg", ".srv", ".action"))
    generated = sorted(re.findall(r'"((?:msg|srv|action)/[^"]+)"', cmake))
    assert files == generated, f"{pkg}: interface files {files} but rosidl_generate_interfaces lists {generated}"
    used = set()
    for f in files:
        for line in (folder / f).read_text().splitlines():
            m = re.match(r"\s*([a-z][a-z0-9_]*)/[A-Z]\w*(\[\d*\])?\s", line)
            if m and m.group(1) != pkg:
                used.add(m.group(1))
    used |= {"action_msgs"} if any(f.endswith(".action") for f in files) else set()
    depends = set(re.findall(r"<depend>([^<]+)</depend>", xml))
    deps_line = re.search(r"DEPENDENCIES([^)]*)\)", cmake)
    assert used == depends == set(deps_line.group(1).split() if deps_line else ()), \
        f"{pkg}: messages use {sorted(used)}, package.xml depends on {sorted(depends)}, CMakeLists.txt on " \
        f"{deps_line.group(1).split() if deps_line else []}"
    assert "<member_of_group>rosidl_interface_packages</member_of_group>" in xml


def test_entry_points_name_every_verb_and_node_module():
    """pyproject.toml (pip) and each setup.py (colcon) announce the same verbs and nodes."""
    from importlib.metadata import entry_points

    from croprow_msgs_py.plugins import NODE_GROUP, VERB_GROUP

    nodes = {ep.name: ep.value for ep in entry_points(group=NODE_GROUP)}
    assert nodes == {"perception": "croprow_perception.ros.node", "controller": "croprow_control.node",
                     "sim": "croprow_sim.node", "replay": "croprow_bringup.bag_replay"}
    verbs = {ep.name: ep.value for ep in entry_points(group=VERB_GROUP)}
    setups = "".join((ROOT / pkg / "setup.py").read_text() for pkg in PACKAGES)
    for name, value in {**nodes, **verbs}.items():
        assert f"{name} = {value}" in setups, f"{name} = {value} missing from the colcon setup.py files"
