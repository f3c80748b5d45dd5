"""Verbs of the graph tools: launch, topic (and bench graph)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import names

NODE_MODULES = {
    "perception": "croprow_perception.node",
    "controller": "croprow_control.node",
    "sim": "croprow_sim.node",
    "replay": "croprow_msgs_py.bag_replay",
}


def register(sub: argparse._SubParsersAction, bench: argparse._SubParsersAction) -> None:
    p = sub.add_parser("launch", help="start the node graph (robot, sim or replay), one process per node",
                       description="Everything after --ros-args is passed to every node.")
    p.add_argument("mode", choices=["robot", "sim", "replay"])
    p.add_argument("bag", nargs="?", type=Path, help="bag to replay (mode replay)")
    p.add_argument("--params", type=Path, default=None, help="ROS parameter YAML (/**: ros__parameters: …)")
    p.add_argument("--dds", choices=["loopback", "network", "system"], default="loopback",
                   help="FastDDS profile: loopback (default, this machine only), network (multi-machine), "
                        "system (leave DDS settings alone)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for all nodes")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--armed", action="store_true", help="start the controller armed (robot/replay)")
    p.add_argument("--no-controller", action="store_true", help="replay: perception only")
    p.add_argument("--scenario", type=Path, default=None, help="sim: scenario YAML")
    p.set_defaults(func=cmd_launch)

    t = sub.add_parser("topic", help="inspect topics: list, echo, hz").add_subparsers(dest="topic_verb", required=True)
    q = t.add_parser("list", help="topics and types in the graph")
    q.add_argument("--wait", type=float, default=1.5, help="seconds of discovery")
    q.set_defaults(func=cmd_topic_list)
    q = t.add_parser("echo", help="print messages (croprow lines decoded, images summarised)")
    q.add_argument("topic")
    q.add_argument("type", nargs="?", default=None, help="message type, e.g. sensor_msgs/msg/Image (default: discovered)")
    q.add_argument("--once", action="store_true")
    q.add_argument("--count", type=int, default=None)
    q.add_argument("--csv", action="store_true", help="CSV with a header line instead of JSON lines")
    q.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the topic to appear")
    q.add_argument("--reliable", action="store_true", help="subscribe reliable (default best effort)")
    q.set_defaults(func=cmd_topic_echo)
    q = t.add_parser("hz", help="receive rate of a topic")
    q.add_argument("topic")
    q.add_argument("type", nargs="?", default=None)
    q.add_argument("--window", type=int, default=100)
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    q.add_argument("--wait", type=float, default=5.0)
    q.set_defaults(func=cmd_topic_hz)

    b = bench.add_parser("graph", help="camera stamp → cmd_vel latency and rate at 30 Hz over DDS")
    b.add_argument("--seconds", type=float, default=10.0)
    b.add_argument("--rate", type=float, default=30.0)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench_graph)


def graph_nodes(args: argparse.Namespace, extra_ros: list[str]):
    """The NodeSpecs of a launch mode."""
    from .launcher import NodeSpec, param_file_args

    common = param_file_args(args.params) + list(extra_ros)
    sim_time = ["-p", "use_sim_time:=true"] if args.mode == "sim" else []
    nodes = []
    if args.mode == "sim":
        sim_args = ["-p", f"scenario:={args.scenario.resolve()}"] if args.scenario else []
        nodes.append(NodeSpec("sim", NODE_MODULES["sim"], ros_args=sim_args + common))
    if args.mode == "replay":
        if args.bag is None:
            raise SystemExit("croprow launch replay needs a BAG")
        nodes.append(NodeSpec("replay", NODE_MODULES["replay"], args=[str(args.bag), "--clock"], required=False))
        sim_time = ["-p", "use_sim_time:=true"]
    nodes.append(NodeSpec("perception", NODE_MODULES["perception"], ros_args=sim_time + common))
    if not (args.mode == "replay" and args.no_controller):
        armed = args.mode == "sim" or (args.armed and args.mode != "replay")
        nodes.append(NodeSpec("controller", NODE_MODULES["controller"],
                              ros_args=sim_time + ["-p", f"armed_on_start:={'true' if armed else 'false'}"] + common))
    return nodes


def cmd_launch(args: argparse.Namespace) -> int:
    from .dds import graph_environment
    from .launcher import Graph

    extra = getattr(args, "ros_args", [])
    nodes = graph_nodes(args, extra)
    graph = Graph(nodes, graph_environment(args.dds, args.domain_id))
    return graph.run(args.duration)


def cmd_topic_list(args: argparse.Namespace) -> int:
    from .topic_tool import list_topics

    for topic, types in list_topics(wait=args.wait):
        print(f"{topic} [{types}]")
    return 0


def cmd_topic_echo(args: argparse.Namespace) -> int:
    from .topic_tool import echo

    count = 1 if args.once else args.count
    echo(args.topic, args.type, count, args.csv, args.wait, reliable=args.reliable)
    return 0


def cmd_topic_hz(args: argparse.Namespace) -> int:
    from .topic_tool import hz

    hz(args.topic, args.type, args.window, args.duration, args.wait)
    return 0


def cmd_bench_graph(args: argparse.Namespace) -> int:
    from .graph_bench import bench_graph

    result = bench_graph(seconds=args.seconds, rate=args.rate)
    table = result.pop("table")
    print(json.dumps(result) if args.json else table)
    return 0


__all__ = ["register", "names"]
