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

    bg = sub.add_parser("bag", help="rosbag2 tools: record, info, replay, detect").add_subparsers(
        dest="bag_verb", required=True)
    q = bg.add_parser("record", help="record live topics into a rosbag2 bag")
    q.add_argument("out", type=Path)
    q.add_argument("--topics", nargs="+", default=None, help="default: every topic discovered")
    q.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    q.set_defaults(func=cmd_bag_record)
    q = bg.add_parser("info", help="topics, types, counts and duration of a bag")
    q.add_argument("bag", type=Path)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_bag_info)
    from .bag_replay import add_replay_args, run_replay

    q = bg.add_parser("replay", help="publish a bag into the live graph with its original timing")
    add_replay_args(q)
    q.set_defaults(func=run_replay)
    q = bg.add_parser("detect", help="offline perception on every image of a bag → new bag + summary")
    q.add_argument("bag", type=Path)
    q.add_argument("--out", type=Path, required=True, help="output bag folder")
    q.add_argument("--topic", default=None, help="image topic (default: the bag's only image topic)")
    q.add_argument("--overlays", action="store_true", help="also write the debug overlay topic")
    q.add_argument("--storage", choices=["mcap", "sqlite3"], default=None, help="default: as the input")
    q.add_argument("--model", default=None)
    q.add_argument("--threads", type=int, default=None)
    q.set_defaults(func=cmd_bag_detect)

    b = bench.add_parser("graph", help="camera stamp → cmd_vel latency and rate at 30 Hz over DDS",
                         description="Everything after --ros-args goes to the perception node "
                                     "(e.g. --ros-args -p threads:=1 -p publish_overlay:=true).")
    b.add_argument("--seconds", type=float, default=10.0)
    b.add_argument("--rate", type=float, default=30.0, help="camera frames per second")
    b.add_argument("--width", type=int, default=640, help="camera image width (rgb8)")
    b.add_argument("--height", type=int, default=360, help="camera image height")
    b.add_argument("--compressed", action="store_true", help="feed JPEG CompressedImage frames instead of rgb8")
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


def _bag_errors(fn):
    def wrapped(args):
        from .bags import BagError

        try:
            return fn(args)
        except BagError as exc:
            print(f"croprow: {exc}", file=sys.stderr)
            return 2
    return wrapped


@_bag_errors
def cmd_bag_record(args: argparse.Namespace) -> int:
    from .bags import record

    record(args.out, args.topics, args.storage, args.duration)
    return 0


@_bag_errors
def cmd_bag_info(args: argparse.Namespace) -> int:
    from .bags import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(info, indent=1) if args.json else format_info(info))
    return 0


@_bag_errors
def cmd_bag_detect(args: argparse.Namespace) -> int:
    from croprow_perception.bag_detect import bag_detect
    from croprow_perception.detector import CropRowDetector
    from croprow_perception.model_io import ModelLoadError

    try:
        detector = CropRowDetector(args.model, threads=args.threads)
    except ModelLoadError as exc:
        raise SystemExit(f"croprow: {exc}") from None
    s = bag_detect(args.bag, args.out, args.topic, args.overlays, detector, args.storage)
    print(json.dumps(s, indent=1))
    print(f"{s['frames']} frames at {s['frames_per_s']:.1f} frames/s; rows found in {s['rows_found']}; "
          f"written {args.out} (+ .jsonl, .csv, .png)", file=sys.stderr)
    return 0


def cmd_bench_graph(args: argparse.Namespace) -> int:
    from .graph_bench import bench_graph

    if args.seconds <= 0 or args.rate <= 0 or min(args.width, args.height) < 16:
        raise SystemExit("croprow: bench graph needs --seconds > 0, --rate > 0 and an image of at least 16x16 px")
    result = bench_graph(seconds=args.seconds, rate=args.rate, width=args.width, height=args.height,
                         perception_args=getattr(args, "ros_args", []), compressed=args.compressed)
    table = result.pop("table")
    print(json.dumps(result) if args.json else table)
    return 0


__all__ = ["register", "names"]
