"""Package boundaries, checked on the source: dependencies point one way, algorithms import no ROS,
and every package.xml lists exactly what its code imports."""
import ast
import re
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("croprow_msgs_py", "croprow_perception", "croprow_control", "croprow_sim")
# which croprow packages each package may import: the contract depends on none of ours
ALLOWED = {
    "croprow_msgs_py": set(),
    "croprow_perception": {"croprow_msgs_py"},
    "croprow_control": {"croprow_msgs_py"},
    "croprow_sim": {"croprow_msgs_py"},
}
# the one module that may compose the packages: the in-process closed loop runs perception's and the
# controller's per-frame code on the simulator's frames without DDS (croprow_sim/fastloop.py, no ROS);
# croprow_sim's other modules reach the two only through the graph
COMPOSERS = {("croprow_sim", "fastloop"): {"croprow_perception", "croprow_control"}}
ROS_MODULES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "sensor_msgs", "geometry_msgs", "nav_msgs",
               "diagnostic_msgs", "rosgraph_msgs", "std_srvs", "std_msgs", "visualization_msgs"}
# the thin adapters and graph tools: the only modules that may import ROS
ROS_ADAPTERS = {
    "croprow_msgs_py": {"bag_replay", "bags", "cli", "commands", "diagnostics", "image_conv", "line_msg", "msgtypes",
                        "node_main", "param_tool", "params", "probe", "qos", "session", "stamps", "topic_tool", "view"},
    "croprow_perception": {"node", "bag_detect", "bag_bench", "graph_bench", "camera_standin", "calibrate_io"},
    "croprow_control": {"node"},
    "croprow_sim": {"node", "experiment", "field_experiment", "soak"},
}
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


@pytest.mark.parametrize("pkg", PACKAGES)
def test_dependencies_point_one_way(pkg):
    for f, imps in modules(pkg):
        ours = {m for m in imps if m.startswith("croprow_")} - {pkg}
        allowed = ALLOWED[pkg] | COMPOSERS.get((pkg, f.stem), set())
        assert ours <= allowed, f"{f.relative_to(ROOT)} imports {sorted(ours - allowed)}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_algorithms_import_no_ros(pkg):
    for f, imps in modules(pkg):
        if f.stem in ROS_ADAPTERS[pkg] or f.stem == "__init__":
            continue
        assert not imps & ROS_MODULES, f"{f.relative_to(ROOT)} is an algorithm module but imports {imps & ROS_MODULES}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_lists_what_the_code_imports(pkg):
    xml = (ROOT / pkg / "package.xml").read_text()
    declared = set(re.findall(r"<exec_depend>([^<]+)</exec_depend>", xml))
    declared |= {f"pip:{name}" for name in re.findall(r"<!-- pip: (\S+)", xml)}
    used = set()
    for _, imps in modules(pkg):
        for m in imps:
            if m in sys.stdlib_module_names or m == "__future__" or m == pkg:
                continue
            used.add(PYTHON_DEPS.get(m, m))
    assert used == declared, f"{pkg}/package.xml: missing {sorted(used - declared)}, unused {sorted(declared - used)}"


def test_entry_points_name_every_verb_and_node_module():
    """pyproject.toml (pip) and each setup.py (colcon) announce the same verbs and nodes."""
    from importlib.metadata import entry_points

    from croprow_msgs_py.plugins import NODE_GROUP, VERB_GROUP

    nodes = {ep.name: ep.value for ep in entry_points(group=NODE_GROUP)}
    assert nodes == {"perception": "croprow_perception.node", "controller": "croprow_control.node",
                     "sim": "croprow_sim.node", "replay": "croprow_msgs_py.bag_replay"}
    verbs = {ep.name: ep.value for ep in entry_points(group=VERB_GROUP)}
    setups = "".join((ROOT / pkg / "setup.py").read_text() for pkg in PACKAGES)
    for name, value in {**nodes, **verbs}.items():
        assert f"{name} = {value}" in setups, f"{name} = {value} missing from the colcon setup.py files"
