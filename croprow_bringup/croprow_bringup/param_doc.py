"""The parameter reference (docs/user/parameters.md), written from the nodes' parameter dataclasses.

    python -m croprow_bringup.param_doc --out docs/user/parameters.md   # write it
    python -m croprow_bringup.param_doc --check docs/user/parameters.md # exit 1 when it is stale

The contract imports nothing of the packages built on it, so the nodes are found as the launcher
finds them (entry points, ``plugins.node_modules``), with croprow_bringup's own lifecycle manager.
Each node module hands its dataclasses to one ``ParameterHandler(self, {key: (Dataclass, "prefix."), …})``
call; that call is read from the module's source, so the reference lists exactly the groups the node
declares, in its order.
"""
from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import math
import sys
from pathlib import Path

from croprow_msgs_py.config import Setting, describe, renamed
from croprow_msgs_py.plugins import node_modules

COMMAND = "python -m croprow_bringup.param_doc --out docs/user/parameters.md"
# croprow_bringup's own node beside the plug-in nodes: the lifecycle manager `croprow launch` starts
OWN_NODES = {"lifecycle": "croprow_bringup.lifecycle_manager"}


def all_node_modules() -> dict[str, str]:
    """Short name → module of every node that declares croprow parameters: the installed ones and ours."""
    return {**node_modules(), **OWN_NODES}


def node_parameters(module) -> tuple[str, list[tuple[str, type]]]:
    """(node name, [(prefix, dataclass), …]) of a node module, from its ParameterHandler call."""
    tree = ast.parse(inspect.getsource(module))
    node_name, groups = "", []
    for call in ast.walk(tree):
        if not isinstance(call, ast.Call):
            continue
        func = call.func
        # super().__init__(names.X, …): the node's name
        if (isinstance(func, ast.Attribute) and func.attr == "__init__" and call.args
                and isinstance(func.value, ast.Call) and getattr(func.value.func, "id", "") == "super"):
            node_name = _value(module, call.args[0])
        if getattr(func, "id", "") == "ParameterHandler" and len(call.args) >= 2 and isinstance(call.args[1], ast.Dict):
            for value in call.args[1].values:
                cls_node, prefix_node = value.elts
                groups.append((prefix_node.value, getattr(module, cls_node.id)))
    return node_name, groups


def node_groups(modules: dict[str, str] | None = None) -> dict[str, list[tuple[str, type]]]:
    """ROS node name → [(prefix, dataclass), …] of every installed node that declares parameters."""
    modules = all_node_modules() if modules is None else modules
    out = {}
    for short in sorted(modules):
        node_name, groups = node_parameters(importlib.import_module(modules[short]))
        if groups:
            out[node_name] = groups
    return out


def _value(module, expr: ast.expr):
    """A constant, a module-level name or ``module.NAME`` as the node module sees it."""
    if isinstance(expr, ast.Constant):
        return expr.value
    if isinstance(expr, ast.Name):
        return getattr(module, expr.id)
    if isinstance(expr, ast.Attribute):
        return getattr(_value(module, expr.value), expr.attr)
    raise ValueError(f"cannot read {ast.dump(expr)} in {module.__name__}")


def _type(default) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, tuple) and default and all(isinstance(v, str) for v in default):
        return "string[]"
    if isinstance(default, tuple):
        return f"float[{len(default)}]"
    return type(default).__name__


def _shown(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    if isinstance(value, tuple):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    return str(value)


def _range(s: Setting) -> str:
    if s.low is None and s.high is None:
        return ""
    low = "" if s.low is None else _shown(s.low)
    high = "" if s.high is None else _shown(s.high)
    return f"{low} … {high}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render(modules: dict[str, str] | None = None) -> str:
    """The reference as Markdown, for the installed nodes (``modules``: short name → module)."""
    modules = all_node_modules() if modules is None else modules
    out = ["# Parameter reference", "",
           f"Generated from the nodes' parameter dataclasses by `{COMMAND}`; do not edit by hand",
           "(`tests/test_project_files.py` fails when this file is stale).", "",
           "Set them in a parameter file (`croprow launch … --params FILE`, `ros2 launch croprow_bringup "
           "robot.launch.py params_file:=FILE`; examples in `croprow_bringup/params/`, checked by "
           "`croprow param check FILE`), as `--ros-args -p NAME:=VALUE`, "
           "or on a running node with `croprow param set NODE NAME VALUE`. *live*: a running node applies a new "
           "value at once (or refuses it with the reason); *fixed*: declared read-only, set at start-up only.", ""]
    for short in sorted(modules):
        module = importlib.import_module(modules[short])
        node_name, groups = node_parameters(module)
        if not groups:
            continue
        out += [f"## `{node_name}` (`croprow launch` node `{short}`, module `{modules[short]}`)", ""]
        for prefix, cls in groups:
            where = f"{cls.__name__} (`{cls.__module__}`)"
            title = f"`{prefix}*` — {where}" if prefix else where
            doc = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ")
            if doc.startswith(cls.__name__ + "("):  # dataclass's generated signature, no docstring
                doc = ""
            out += [f"### {title}", ""]
            if doc:
                out += [doc, ""]
            out += ["| name | type | default | range | live | description |", "|---|---|---|---|---|---|"]
            for s in describe(cls):
                out.append(f"| `{prefix}{s.name}` | {_type(s.default)} | {_cell(_shown(s.default))} | "
                           f"{_range(s)} | {'live' if s.live else 'fixed'} | {_cell(s.doc)} |")
            out.append("")
            moved = renamed(cls)
            if moved:
                out += ["Earlier names, refused at start-up and by `croprow param check` with the name now: "
                        + ", ".join(f"`{prefix}{old}` → `{prefix}{new}`" for old, new in moved.items()) + ".", ""]
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m croprow_bringup.param_doc", description=__doc__.split("\n")[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--out", type=Path, help="write the reference to this file")
    what.add_argument("--check", type=Path, help="exit 1 when this file differs from the reference")
    args = parser.parse_args(argv)
    text = render()
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")
        return 0
    if not args.check.is_file() or args.check.read_text() != text:
        print(f"croprow: {args.check} is stale; refresh it with: {COMMAND}", file=sys.stderr)
        return 1
    print(f"{args.check} is current")
    return 0


if __name__ == "__main__":
    sys.exit(main())
