"""Check ROS 2 parameter files against the nodes' declared parameters, as the nodes would take them.

    croprow param check FILE…    # one line per problem; exit 1 when there is one

Every name under a node's ``ros__parameters`` must be one the node declares (or rclpy's own, such as
``use_sim_time``). Every value is then declared the node's way: rclpy reads the file with rcl's own
parser and refuses a wrong type or an out-of-range number, and the parameter dataclasses refuse what
their ``__post_init__`` rejects (croprow_msgs_py.params.ParameterHandler, the code the nodes run).
A key is a node name, ``/NAMESPACE/NAME``, ``/**/NAME`` (any namespace) or ``/**`` (every node).
"""
from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import yaml

from croprow_msgs_py.config import describe, renamed
from croprow_msgs_py.errors import ConfigError, StartupError

# rclpy's parameters on every node, and the prefix of its QoS overrides
ROS_OWN = {"use_sim_time", "start_type_description_service"}
ROS_OWN_PREFIX = "qos_overrides."


def flatten(params: dict, prefix: str = "") -> dict[str, Any]:
    """Nested ``a: {b: 1}`` as ``{"a.b": 1}`` (rcl reads both spellings alike)."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _placement(key: str, nodes: list[str]) -> tuple[str, list[str]]:
    """(namespace to declare the nodes in, node names) of a parameter-file key."""
    tokens = [t for t in str(key).strip("/").split("/") if t]
    name = tokens[-1] if tokens else ""
    space = [("x" if t == "*" else t) for t in tokens[:-1] if t != "**"]  # ** matches no token too
    targets = list(nodes) if name in ("**", "*") else [name] if name in nodes else []
    return "/" + "/".join(space), targets


def _declare(path: Path, namespace: str, node_name: str, groups: list[tuple[str, type]]) -> str | None:
    """Declare ``node_name``'s parameters from ``path`` as the node does; the refusal, if any."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.node import Node

    from croprow_msgs_py.params import ParameterHandler

    context = rclpy.Context()
    try:
        rclpy.init(args=["croprow_param_check", "--ros-args", "--params-file", str(path)], context=context)
    except RuntimeError as exc:  # rcl's parser refused the file (rclpy's RCLError)
        return f"rcl cannot read it: {exc}"
    try:
        node = Node(node_name, namespace=namespace, context=context, start_parameter_services=False,
                    enable_rosout=False)
        try:
            ParameterHandler(node, {str(i): (cls, prefix) for i, (prefix, cls) in enumerate(groups)})
        except (StartupError, ParameterException) as exc:
            return f"{node_name}: {exc}"
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return None


def check(path: Path, nodes: dict[str, list[tuple[str, type]]] | None = None) -> list[str]:
    """The problems of parameter file ``path`` (empty: every name is declared and every value valid);
    ``nodes``: node name → [(prefix, dataclass), …] (default: the installed nodes, param_doc.node_groups)."""
    if nodes is None:
        from .param_doc import node_groups

        nodes = node_groups()
    if not path.is_file():
        raise ConfigError(f"params file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        return [f"{path}: not valid YAML: {exc}"]
    if not isinstance(data, dict) or not all(isinstance(v, dict) and list(v) == ["ros__parameters"]
                                             and isinstance(v["ros__parameters"], dict) for v in data.values()):
        return [f"{path}: must map node names (or /**) to 'ros__parameters:' and nothing else"]
    declared = {n: {prefix + s.name for prefix, cls in groups for s in describe(cls)} for n, groups in nodes.items()}
    problems, placements = [], set()
    for key, body in data.items():
        namespace, targets = _placement(key, list(nodes))
        if not targets:
            problems.append(f"{path}: {key}: no croprow node has that name (nodes: {', '.join(sorted(nodes))})")
            continue
        known = set().union(*(declared[t] for t in targets))
        for name in flatten(body["ros__parameters"]):
            if name in known or name in ROS_OWN or name.startswith(ROS_OWN_PREFIX):
                continue
            moved = {prefix + old: prefix + new for t in targets for prefix, cls in nodes[t]
                     for old, new in renamed(cls).items()}
            if name in moved:
                problems.append(f"{path}: {key}: {name} is now {moved[name]} (units in the name)")
                continue
            close = difflib.get_close_matches(name, sorted(known), n=1)
            problems.append(f"{path}: {key}: {', '.join(targets)} declares no parameter {name}"
                            + (f" (did you mean {close[0]}?)" if close else ""))
        placements |= {(namespace, t) for t in targets}
    for namespace, name in sorted(placements):
        refused = _declare(path, namespace, name, nodes[name])
        if refused and "(units in the name)" not in refused:  # an earlier name is reported above, once
            problems.append(f"{path}: {refused}")
    return problems
