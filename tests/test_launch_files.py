"""The bring-up files of apt ROS users: every launch file starts executables that its packages install,
names parameter files that exist and are installed, and every parameter file holds only names the
nodes declare, with values they accept.

The launch files import launch / launch_ros, which the venv lacks, so they are read as source (ast). The
parameter check declares the nodes' parameters on in-process rclpy nodes (marked graph).
"""
import ast
import fnmatch
import subprocess
import sys
from pathlib import Path

import pytest

from croprow_bringup.param_files import check
from croprow_msgs_py import names
from croprow_msgs_py.errors import ConfigError

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "croprow_bringup"
LAUNCH_FILES = sorted((BRINGUP / "launch").glob("*.launch.py"))
PARAM_FILES = sorted((BRINGUP / "params").glob("*.yaml"))
NODE_ACTIONS = {"Node", "LifecycleNode"}


def _name(func: ast.expr) -> str:
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""


def _calls(tree: ast.AST, names: set[str]):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and _name(n.func) in names]


def _keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def _setup_args(pkg: str) -> list[ast.expr]:
    """The arguments of ``setup_package(…)`` in ``pkg``/setup.py (see ament_setup.py)."""
    tree = ast.parse((ROOT / pkg / "setup.py").read_text())
    (call,) = _calls(tree, {"setup_package"})
    return call.args


def console_scripts(pkg: str) -> dict[str, str]:
    """Script name → "module:function" of the package's console scripts, what ``ros2 run`` finds."""
    return ast.literal_eval(_setup_args(pkg)[2])


def data_files(pkg: str) -> dict[str, str]:
    args = _setup_args(pkg)
    return ast.literal_eval(args[4]) if len(args) > 4 else {}


def test_the_three_launch_files_exist():
    assert {p.name for p in LAUNCH_FILES} == {"robot.launch.py", "sim.launch.py", "replay.launch.py"}
    assert {p.name for p in PARAM_FILES} >= {"husky_a200_d435i.yaml", "generic.yaml", "sim.yaml"}


@pytest.mark.parametrize("pkg,script", [("croprow_perception", "perception_node"),
                                        ("croprow_control", "controller_node"), ("croprow_sim", "sim_node"),
                                        ("croprow_bringup", "replay_node")])
def test_each_node_is_a_ros2_run_executable(pkg, script):
    scripts = console_scripts(pkg)
    assert script in scripts, f"{pkg}/setup.py has no console script {script}"
    # ament_python: ros2 run looks in lib/<package>, where setup.cfg installs the scripts
    assert f"install_scripts=$base/lib/{pkg}" in (ROOT / pkg / "setup.cfg").read_text()


@pytest.mark.parametrize("pkg", ["croprow_perception", "croprow_control", "croprow_sim", "croprow_bringup"])
def test_console_scripts_name_functions_that_exist(pkg):
    for script, target in console_scripts(pkg).items():
        module, _, function = target.partition(":")
        path = ROOT / pkg / Path(*module.split(".")).with_suffix(".py")
        assert path.is_file(), f"{script}: no module {module} ({path.relative_to(ROOT)})"
        defined = {n.name for n in ast.parse(path.read_text()).body if isinstance(n, ast.FunctionDef)}
        assert function in defined, f"{script}: {module} defines no {function}()"


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_starts_installed_executables(path):
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    nodes = _calls(tree, NODE_ACTIONS)
    assert nodes, f"{path.name} starts no node"
    for call in nodes:
        package, executable = _keyword(call, "package"), _keyword(call, "executable")
        assert isinstance(package, ast.Constant) and isinstance(executable, ast.Constant), \
            f"{path.name}:{call.lineno}: package and executable must be literal strings"
        assert (ROOT / package.value / "package.xml").is_file(), f"{path.name}: no package {package.value}"
        scripts = console_scripts(package.value)
        assert executable.value in scripts, \
            f"{path.name}:{call.lineno}: {package.value} has no executable {executable.value} (has {sorted(scripts)})"


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_names_installed_parameter_files(path):
    tree = ast.parse(path.read_text())
    found = 0
    for call in _calls(tree, {"PathJoinSubstitution"}):
        first, *parts = call.args[0].elts
        assert _name(first.func) == "FindPackageShare"
        pkg = first.args[0].value
        rel = "/".join(p.value for p in parts)
        assert (ROOT / pkg / rel).is_file(), f"{path.name}:{call.lineno}: {pkg}/{rel} does not exist"
        folder, name = rel.rsplit("/", 1)
        pattern = data_files(pkg).get(folder)
        assert pattern and fnmatch.fnmatch(rel, pattern), f"{pkg}/setup.py does not install {rel} in share/{pkg}"
        found += 1
    assert found, f"{path.name} names no parameter file"


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_declares_every_argument_it_uses(path):
    tree = ast.parse(path.read_text())
    used = {c.args[0].value for c in _calls(tree, {"LaunchConfiguration"})}
    declared = {c.args[0].value for c in _calls(tree, {"DeclareLaunchArgument"})}
    assert used == declared, f"{path.name}: used {sorted(used)}, declared {sorted(declared)}"


def _node_name(pkg: str, executable: str) -> str:
    """The ROS name of the node an executable starts (its ``super().__init__(names.X)``, as param_doc reads it)."""
    import importlib

    from croprow_bringup.param_doc import node_parameters

    module = console_scripts(pkg)[executable].partition(":")[0]
    return node_parameters(importlib.import_module(module))[0]


def _parameters(call: ast.Call) -> dict:
    """The literal dicts in a Node's ``parameters=[…]``, merged in order (substitutions left out)."""
    merged = {}
    for item in getattr(_keyword(call, "parameters"), "elts", []):
        if isinstance(item, ast.Dict):
            merged.update({k.value: v for k, v in zip(item.keys, item.values)})
    return merged


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_starts_managed_nodes_and_the_lifecycle_manager_for_exactly_them(path):
    tree = ast.parse(path.read_text())
    constants = {n.targets[0].id: n.value for n in tree.body if isinstance(n, ast.Assign)}
    managers, managed = [], []
    for call in _calls(tree, NODE_ACTIONS):
        package, executable = _keyword(call, "package").value, _keyword(call, "executable").value
        if (package, executable) == ("croprow_bringup", "lifecycle_manager"):
            managers.append(call)
            continue
        params = {}
        for item in getattr(_keyword(call, "parameters"), "elts", []):
            if isinstance(item, ast.Name) and item.id in constants:
                item = constants[item.id]
            if isinstance(item, ast.Dict):
                params.update({k.value: v for k, v in zip(item.keys, item.values)})
        if "managed" in params:
            assert ast.literal_eval(params["managed"]) is True, f"{path.name}:{call.lineno}: managed is not true"
            managed.append((_node_name(package, executable), _keyword(call, "namespace")))
    assert len(managers) == 1, f"{path.name} starts {len(managers)} lifecycle managers"
    assert "lifecycle_manager" in console_scripts("croprow_bringup")
    (manager,) = managers
    params = _parameters(manager)
    node_names = ast.literal_eval(params["node_names"])
    assert node_names == [n for n, _ in managed], f"{path.name}: node_names {node_names}, managed nodes {managed}"
    assert node_names == [names.PERCEPTION_NODE, names.CONTROLLER_NODE]  # perception before the controller
    assert ast.literal_eval(params["autostart"]) is True
    # relative node names resolve in the manager's namespace: the same as the nodes'
    spaces = {ast.dump(ns) if ns is not None else None for _, ns in managed}
    manager_ns = _keyword(manager, "namespace")
    assert spaces == {ast.dump(manager_ns) if manager_ns is not None else None}, f"{path.name}: namespaces differ"


def test_launch_files_are_installed():
    pattern = data_files("croprow_bringup")["launch"]
    assert all(fnmatch.fnmatch(f"launch/{p.name}", pattern) for p in LAUNCH_FILES)


@pytest.mark.graph
@pytest.mark.parametrize("path", PARAM_FILES, ids=lambda p: p.name)
def test_parameter_file_names_declared_parameters_with_valid_values(path):
    assert check(path) == []


def test_husky_file_uses_the_robots_topics():
    import yaml

    data = yaml.safe_load((BRINGUP / "params/husky_a200_d435i.yaml").read_text())
    controller = data["/**/croprow_controller"]["ros__parameters"]
    perception = data["/**/croprow_perception"]["ros__parameters"]
    assert controller["cmd_vel_topic"] == "/a200_0000/cmd_vel"
    assert controller["odom_topic"] == perception["odom_topic"] == "/a200_0000/platform/odom/filtered"
    assert perception["image_topic"] == "/camera/camera/color/image_raw"
    robot = (BRINGUP / "launch/robot.launch.py").read_text()
    assert '"a200_0000"' in robot and "husky_a200_d435i.yaml" in robot


@pytest.mark.graph
def test_check_refuses_unknown_names_wrong_types_ranges_and_invalid_combinations(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("""
/**/croprow_controller:
  ros__parameters:
    linear_sped: 0.4
    linear_speed: 0.4
    watchdog_rate_hz: 20
    mission:
      headland_width: 4.0
/a200_0000/croprow_perception:
  ros__parameters:
    camera:
      pitch_deg: 10.0
croprow_nobody:
  ros__parameters:
    x: 1
""")
    problems = "\n".join(check(bad))
    assert "declares no parameter linear_sped (did you mean linear_speed_mps?)" in problems
    # an earlier name is refused with the name now, never ignored
    assert "linear_speed is now linear_speed_mps (units in the name)" in problems
    assert "mission.headland_width is now mission.headland_width_m" in problems
    assert "'watchdog_rate_hz'" in problems and "INTEGER" in problems  # 20 is not 20.0 to rclpy
    assert "camera.pitch_deg out of range" in problems
    assert "croprow_nobody: no croprow node has that name" in problems
    combination = tmp_path / "combination.yaml"
    combination.write_text("croprow_controller:\n  ros__parameters:\n    min_publish_rate_hz: 50.0\n")
    (problem,) = check(combination)
    assert "min_publish_rate_hz must be within 1 Hz..watchdog_rate_hz" in problem
    with pytest.raises(ConfigError, match="params file not found"):
        check(tmp_path / "missing.yaml")


@pytest.mark.graph
def test_param_check_command(tmp_path):
    good = subprocess.run([sys.executable, "-m", "croprow_bringup.cli", "param", "check", *map(str, PARAM_FILES)],
                          capture_output=True, text=True, timeout=300)
    assert good.returncode == 0, good.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/croprow_sim:\n  ros__parameters:\n    depth_rate_hz: 31.0\n")
    run = subprocess.run([sys.executable, "-m", "croprow_bringup.cli", "param", "check", str(bad)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1
    assert "croprow: " in run.stderr and "depth_rate_hz out of range" in run.stderr
