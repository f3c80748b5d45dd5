"""Verbs of the graph tools: launch, view, dds, topic list|echo|hz, param, bag record|info|replay; the verbs that
run the whole graph are in graph_commands."""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from croprow_msgs_py import names
from croprow_msgs_py.bags import COMPRESSIONS, IMAGE_TOPIC_HELP
from croprow_msgs_py.errors import ConfigError, StartupError
from croprow_msgs_py.plugins import Verbs, examples, renamed

# croprow launch's managed nodes (process name → ROS name, in start-up order) and their lifecycle manager
MANAGED = {"perception": names.PERCEPTION_NODE, "controller": names.CONTROLLER_NODE}
LIFECYCLE = "lifecycle"


def register(verbs: Verbs) -> None:
    p = verbs.verb("launch", help="start the node graph (robot, sim or replay), one process per node",
                   description="Everything after --ros-args is passed to every node.",
                   epilog=examples("croprow launch sim --view",
                                   "croprow launch robot --armed --params my_robot.yaml --dds network",
                                   "croprow launch replay bags/sim_run --no-controller --speed 0.5",
                                   "croprow launch sim --duration 60 --ros-args -p linear_speed_mps:=0.3"))
    p.add_argument("mode", choices=["robot", "sim", "replay"])
    p.add_argument("bag", nargs="?", type=Path, help="bag to replay (mode replay)")
    p.add_argument("--params", type=Path, default=None, help="ROS parameter YAML (/**: ros__parameters: …)")
    p.add_argument("--dds", choices=["loopback", "network", "system"], default="loopback",
                   help="FastDDS profile: loopback (default, this machine only), network (multi-machine), "
                        "system (leave DDS settings alone)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for all nodes")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--armed", action="store_true", help="start the controller armed (robot/replay)")
    p.add_argument("--controller", action=argparse.BooleanOptionalAction, default=True,
                   help="replay: start the controller too (--no-controller: perception only)")
    p.add_argument("--image-topic", default=None, metavar="TOPIC",
                   help=f"replay: {IMAGE_TOPIC_HELP}; it is played with the bag's camera_info, IMU, TF and "
                        "odometry topics on the bag's /clock")
    p.add_argument("--loop", action="store_true", help="replay: play the bag again and again (else stop at its end)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="replay: playback speed factor (below 1 lets a slow machine answer every frame)")
    renamed(p, "--rate", "--speed")
    p.add_argument("--scenario", default=None, help="sim: scenario YAML, or a name (default, hard, field)")
    p.add_argument("--at-row-end", default=None, choices=("stop", "turn_left", "turn_right", "serpentine"),
                   help="controller: what to do at a row's end (default stop; sim: serpentine on the field scenario)")
    p.add_argument("--rows", type=int, default=None, help="controller: rows to drive in serpentine (0 = no limit)")
    p.add_argument("--compressed", action="store_true",
                   help="robot: perception takes the camera's JPEG stream <image_topic>/compressed "
                        "(what an outside driver on stock DDS settings delivers whole, docs/user/robot.md)")
    p.add_argument("--view", action="store_true",
                   help="also start the live view (Foxglove WebSocket on 127.0.0.1:8765, see 'croprow view')")
    p.add_argument("--respawn", type=int, default=0, metavar="N",
                   help="restart a node that dies, at most N times each (default 0: a death stops the graph)")
    p.set_defaults(func=cmd_launch)

    v = verbs.verb("view", help="live view in the browser: a Foxglove WebSocket server (camera, row, cmd_vel, "
                                "mission, diagnostics, top-down)",
                   description="Open https://app.foxglove.dev (or Foxglove desktop) → Open connection → "
                               "ws://127.0.0.1:8765, then import docs/foxglove/croprow_layout.json. It only "
                               "listens: the graph runs the same without it.",
                   epilog=examples("croprow view", "croprow view --host 0.0.0.0 --dds network",
                                   "croprow view --write-layout my_layout.json"))
    v.add_argument("--host", default="127.0.0.1", help="interface to serve on (0.0.0.0: the robot's network)")
    v.add_argument("--port", type=int, default=8765, help="TCP port (default 8765)")
    v.add_argument("--camera-topic", default=None, help="camera image topic (default realsense's colour topic)")
    v.add_argument("--compressed", action="store_true", help="show <camera-topic>/compressed (no re-encoding)")
    v.add_argument("--image-rate", type=float, default=10.0, help="Hz at most per image channel")
    v.add_argument("--image-width", type=int, default=640, help="raw frames are scaled to this width")
    v.add_argument("--dds", choices=["loopback", "network", "system"], default="loopback",
                   help="the FastDDS profile to join the graph with (as 'croprow launch --dds')")
    v.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    v.add_argument("--write-layout", type=Path, default=None, metavar="FILE",
                   help="write the Foxglove layout for these channels to FILE and exit")
    v.set_defaults(func=cmd_view)

    d = verbs.group("dds", help="DDS settings for processes croprow does not start (camera drivers)")
    q = d.add_parser("env", help="print the shell lines that give another process croprow's FastDDS profile",
                     description="eval \"$(croprow dds env)\" before 'ros2 launch realsense2_camera …' so that the "
                                 "driver shares croprow's 8 MB shared-memory transport (raw 1280x720 frames "
                                 "arrive whole only then).",
                     epilog=examples("croprow dds env", "croprow dds env --profile network --shell fish"))
    q.add_argument("--profile", choices=["loopback", "network"], default="loopback")
    q.add_argument("--shell", choices=["sh", "fish"], default="sh")
    q.set_defaults(func=cmd_dds_env)

    t = verbs.group("topic", help="inspect topics: list, echo, hz")
    q = t.add_parser("list", help="topics and types in the graph",
                     epilog=examples("croprow topic list", "croprow topic list --wait 5"))
    q.add_argument("--wait", type=float, default=1.5, help="seconds of discovery")
    q.set_defaults(func=cmd_topic_list)
    q = t.add_parser("echo", help="print messages (croprow lines decoded, images summarised)",
                     epilog=examples("croprow topic echo /croprow/line --messages 3",
                                     "croprow topic echo /croprow/line --csv --messages 100"))
    q.add_argument("topic")
    q.add_argument("type", nargs="?", default=None,
                   help="message type, e.g. sensor_msgs/msg/Image (default: discovered)")
    q.add_argument("--once", action="store_true", help="one message (as --messages 1)")
    q.add_argument("--messages", type=int, default=None, help="stop after this many messages (default: Ctrl-C)")
    renamed(q, "--count", "--messages")
    q.add_argument("--csv", action="store_true", help="CSV with a header line instead of JSON lines")
    q.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the topic to appear")
    q.add_argument("--reliable", action="store_true", help="subscribe reliable (default best effort)")
    q.set_defaults(func=cmd_topic_echo)
    q = t.add_parser("hz", help="receive rate of a topic (Hz)",
                     epilog=examples("croprow topic hz /croprow/line", "croprow topic hz /croprow/line --duration 10"))
    q.add_argument("topic")
    q.add_argument("type", nargs="?", default=None)
    q.add_argument("--window", type=int, default=100, help="messages the rate is measured over (default 100)")
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    q.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the topic to appear")
    q.set_defaults(func=cmd_topic_hz)

    pm = verbs.group("param", help="node parameters: list, get, set (applied live or refused), check files")
    q = pm.add_parser("list", help="every parameter of a node with its value",
                      epilog=examples("croprow param list croprow_controller"))
    q.add_argument("node", help="e.g. croprow_controller")
    q.set_defaults(func=cmd_param_list)
    q = pm.add_parser("get", help="one parameter's value",
                      epilog=examples("croprow param get croprow_controller linear_speed_mps"))
    q.add_argument("node")
    q.add_argument("name")
    q.set_defaults(func=cmd_param_get)
    q = pm.add_parser("set", help="set one parameter (the node validates and applies it, or says why not)",
                      epilog=examples("croprow param set croprow_controller linear_speed_mps 0.3",
                                      "croprow param set croprow_perception publish_overlay true"))
    q.add_argument("node")
    q.add_argument("name")
    q.add_argument("value", help="as ros2 param set takes it: 2.0, true, text")
    q.set_defaults(func=cmd_param_set)
    q = pm.add_parser("check", help="check parameter files against the nodes' parameters (names, types, ranges)",
                      epilog=examples("croprow param check croprow_bringup/params/husky_a200_d435i.yaml"))
    q.add_argument("files", nargs="+", type=Path, metavar="FILE")
    q.set_defaults(func=cmd_param_check)

    for verb, armed, text in (("arm", True, "arm the controller: it drives when it sees the row (refused while the "
                                             "emergency stop is pressed)"),
                              ("disarm", False, "disarm the controller: one zero cmd_vel, then it stays silent "
                                                "(the base's twist_mux hands over to the joystick)")):
        q = verbs.verb(verb, help=text, description="Calls the controller's ~/enable service (std_srvs/SetBool), "
                                                    "as 'ros2 service call /croprow_controller/enable' does.",
                           epilog=examples(f"croprow {verb}", f"croprow {verb} --node /a200_0000/croprow_controller"))
        q.add_argument("--node", default="croprow_controller",
                       help="the controller's node name, with its namespace if it has one (default croprow_controller)")
        q.set_defaults(func=cmd_arm, armed=armed)

    bg = verbs.group("bag", help="rosbag2 tools: record, info, replay, detect")
    q = bg.add_parser("record", help="record live topics into a rosbag2 bag",
                      epilog=examples("croprow bag record field_run --duration 60",
                                      "croprow bag record field_run --topics /camera/camera/color/image_raw/compressed "
                                      "/odom --compression zstd"))
    q.add_argument("out", type=Path, metavar="BAG", help="the bag folder to write")
    q.add_argument("--topics", nargs="+", default=None, help="default: every topic discovered")
    q.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    q.add_argument("--compression", choices=COMPRESSIONS, default="none",
                   help="zstd: mcap's chunks (as ros2 bag's zstd presets), sqlite3's messages")
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    q.set_defaults(func=cmd_bag_record)
    q = bg.add_parser("info", help="topics, types, counts and duration of a bag",
                      epilog=examples("croprow bag info bags/sim_run", "croprow bag info bags/sim_run --json"))
    q.add_argument("bag", type=Path)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_bag_info)
    from .bag_replay import add_replay_args, run_replay

    q = bg.add_parser("replay", help="publish a bag into the live graph with its original timing",
                      epilog=examples("croprow bag replay bags/sim_run --clock",
                                      "croprow bag replay bags/husky_d435i --speed 0.5 --loop"))
    add_replay_args(q)
    q.set_defaults(func=run_replay)

    from . import graph_commands

    graph_commands.register(verbs)


def graph_nodes(args: argparse.Namespace, extra_ros: list[str]):
    """The NodeSpecs of a launch mode."""
    from .launcher import NodeSpec, param_file_args
    from .session import node

    if args.respawn < 0:
        raise ConfigError("--respawn must be >= 0")
    if args.speed <= 0:
        raise ConfigError("--speed must be > 0")
    common = param_file_args(args.params) + list(extra_ros)
    sim_time = ["-p", "use_sim_time:=true"] if args.mode == "sim" else []
    perception_input: list[str] = []
    odom: list[str] = []  # replay: the bag's odometry topic for perception and the controller
    nodes = []
    if args.mode == "sim":
        scenario = args.scenario
        if scenario and Path(scenario).is_file():
            scenario = str(Path(scenario).resolve())  # the node's working directory may differ
        sim_args = ["-p", f"scenario:={scenario}"] if scenario else []
        nodes.append(node("sim", sim_args + common, respawn=args.respawn))
    if args.mode == "replay":
        if args.bag is None:
            raise ConfigError("croprow launch replay needs a BAG")
        from croprow_msgs_py.bags import bag_info

        from .bag_tools import replay_plan

        plan = replay_plan(bag_info(args.bag)["topics"], args.image_topic, args.bag)
        replay = node("replay", required=False, ends_graph=not args.loop)
        # the image and the robot's sensors on the bag's clock, not the bag's own lines and cmd_vel (they must
        # not mix with the live nodes' outputs); perception loads its model for a few seconds: wait for it
        replay.args = [str(args.bag), "--clock", "--image-topic", plan.image["topic"], "--start-delay", "60",
                       "--wait-for", plan.image["topic"], "--speed", str(args.speed)] \
            + (["--loop"] if args.loop else [])
        nodes.append(replay)
        sim_time = ["-p", "use_sim_time:=true"]
        perception_input = ["-p", f"image_topic:={plan.image['topic']}",
                            "-p", f"compressed:={'true' if plan.compressed else 'false'}"]
        if plan.camera_info:
            perception_input += ["-p", f"camera_info_topic:={plan.camera_info}"]
        if plan.odometry:
            odom = ["-p", f"odom_topic:={plan.odometry}"]
            perception_input += odom
    elif args.image_topic:
        raise ConfigError("--image-topic is for 'croprow launch replay' (robot: -p image_topic:=…)")
    if args.compressed:
        if args.mode != "robot":
            raise ConfigError("--compressed is for 'croprow launch robot' (sim and replay choose their input)")
        perception_input = ["-p", "compressed:=true"]
    if args.view:
        perception_input += ["-p", "publish_overlay:=true"]  # the view shows it beside the camera
    nodes.append(_managed(node("perception", sim_time + perception_input + common, respawn=args.respawn)))
    if not (args.mode == "replay" and not args.controller):
        armed = args.mode == "sim" or (args.armed and args.mode != "replay")
        mission = []
        if args.at_row_end:
            mission += ["-p", f"mission.at_row_end:={args.at_row_end}"]
        if args.rows is not None:
            mission += ["-p", f"mission.rows:={args.rows}"]
        # the simulator resumes after any outage (trials reset the robot, lockstep frames pause); the robot and a
        # replay keep the default latch: a long outage needs a new arm (croprow_control/law.py, SafetyParams)
        latch = ["-p", "rearm_after_s:=0.0"] if args.mode == "sim" else []
        controller = _managed(node("controller", sim_time + ["-p", f"armed_on_start:={'true' if armed else 'false'}"]
                                   + latch + mission + odom + common, respawn=args.respawn))
        if args.mode != "sim":  # a controller that crashed and came back on a robot waits for an operator's arm
            controller.respawn_ros_args += ["-p", "armed_on_start:=false"]
        nodes.append(controller)
    managed = [MANAGED[spec.name] for spec in nodes if spec.name in MANAGED]
    # the lifecycle manager, stopped first: its Ctrl-C deactivates the controller (a zero) and perception
    nodes.append(NodeSpec(LIFECYCLE, "croprow_bringup.lifecycle_manager",
                          ros_args=common + ["-p", f"node_names:=[{', '.join(managed)}]"], stops_first=True))
    if args.view:
        nodes.append(NodeSpec("view", "croprow_bringup.cli", args=["view"], ros_args=sim_time, required=False))
    return nodes


def _managed(spec):
    """A node brought up by the lifecycle manager; a respawn of it brings itself up (no manager watches it)."""
    spec.respawn_ros_args = [*spec.ros_args, "-p", "managed:=false"]
    spec.ros_args = [*spec.ros_args, "-p", "managed:=true"]
    return spec


def _ours(text: str) -> str:
    """The lifecycle manager's words with the launcher's process names (perception, not croprow_perception)."""
    for label, ros_name in MANAGED.items():
        text = re.sub(rf"(?<![\w/]){ros_name}\b", label, text)
    return text


def lifecycle_watch(name: str, line: str) -> str | None:
    """The launcher's line for the lifecycle manager's summary ("lifecycle: perception configured, active; …")."""
    if name == LIFECYCLE and "]: lifecycle: " in line:
        return _ours("lifecycle: " + line.split("]: lifecycle: ", 1)[1])
    return None


def lifecycle_failure(graph) -> str | None:
    """What stopped the graph when the lifecycle manager did: its ``[FATAL]`` line, with the failing node's reason
    from that node's own output ("configure failed: model file not found: …")."""
    if graph.ended is None or graph.ended[0] != LIFECYCLE or graph.ended[1] == 0:
        return None
    fatal = [ln.split("[FATAL] ", 1)[1] for ln in graph.lines.get(LIFECYCLE, ()) if "[FATAL] " in ln]
    if not fatal:
        return f"the lifecycle manager exited with code {graph.ended[1]}"
    message = fatal[-1]
    failed = re.match(r"lifecycle: (\S+) (\w+) failed", message)
    label = _ours(failed[1]) if failed else ""
    if failed and label in graph.lines:
        said = [ln.split(f"{failed[2]} failed: ", 1)[1] for ln in graph.lines[label] if f"{failed[2]} failed: " in ln]
        if said:  # after "configure failed (it is unconfigured)", before what was brought back down
            message = re.sub(r"failed \([^)]*\)", lambda m: f"{m[0]}: {said[-1]}", message, count=1)
    return _ours(message)


def cmd_launch(args: argparse.Namespace) -> int:
    from .dds import graph_environment
    from .launcher import Graph

    nodes = graph_nodes(args, getattr(args, "ros_args", []))
    graph = Graph(nodes, graph_environment(args.dds, args.domain_id), watch=lifecycle_watch)
    code = graph.run(args.duration)
    failure = lifecycle_failure(graph)
    if failure:
        raise StartupError(failure)
    return code


def cmd_view(args: argparse.Namespace) -> int:
    import os

    from .dds import graph_environment
    try:
        import foxglove  # noqa: F401

        from .view import ViewSettings, layout_json, serve
    except ImportError as exc:
        raise ConfigError(f"croprow view needs foxglove-sdk ({exc}): pip install foxglove-sdk") from None
    if args.write_layout is not None:
        args.write_layout.parent.mkdir(parents=True, exist_ok=True)
        args.write_layout.write_text(layout_json())
        print(f"wrote {args.write_layout}", file=sys.stderr)
        return 0
    settings = ViewSettings(host=args.host, port=args.port, camera_topic=args.camera_topic or names.CAMERA_IMAGE,
                            compressed=args.compressed, image_rate=args.image_rate, image_width=args.image_width)
    # the profile must be in the environment before the participant exists
    os.environ.update(graph_environment(args.dds, base={}))
    return serve(settings, args.duration, getattr(args, "ros_args", []))


def cmd_dds_env(args: argparse.Namespace) -> int:
    from .dds import export_lines

    print("\n".join(export_lines(args.profile, args.shell)))
    return 0


def cmd_topic_list(args: argparse.Namespace) -> int:
    from .topic_tool import list_topics

    for topic, types in list_topics(wait=args.wait):
        print(f"{topic} [{types}]")
    return 0


def cmd_topic_echo(args: argparse.Namespace) -> int:
    from .topic_tool import echo

    count = 1 if args.once else args.messages
    echo(args.topic, args.type, count, args.csv, args.wait, reliable=args.reliable)
    return 0


def cmd_topic_hz(args: argparse.Namespace) -> int:
    from .topic_tool import hz

    hz(args.topic, args.type, args.window, args.duration, args.wait)
    return 0


def cmd_bag_record(args: argparse.Namespace) -> int:
    from .bag_tools import record

    record(args.out, args.topics, args.storage, args.duration, compression=args.compression)
    return 0


def cmd_bag_info(args: argparse.Namespace) -> int:
    from croprow_msgs_py.bags import bag_info

    from .bag_tools import format_info

    info = bag_info(args.bag)
    print(json.dumps(info, indent=1) if args.json else format_info(info))
    return 0


def cmd_param_list(args: argparse.Namespace) -> int:
    from .param_tool import param_list

    param_list(args.node)
    return 0


def cmd_param_get(args: argparse.Namespace) -> int:
    from .param_tool import param_get

    print(param_get(args.node, args.name))
    return 0


def cmd_param_set(args: argparse.Namespace) -> int:
    from .param_tool import param_set

    param_set(args.node, args.name, args.value)
    print(f"{args.name} = {args.value}: set and applied", file=sys.stderr)
    return 0


def cmd_param_check(args: argparse.Namespace) -> int:
    from .param_files import check

    problems = [line for path in args.files for line in check(path)]
    for line in problems:
        print(f"croprow: {line}", file=sys.stderr)
    if not problems:
        print(f"{len(args.files)} parameter file(s): every name declared, every value valid", file=sys.stderr)
    return 1 if problems else 0


def cmd_arm(args: argparse.Namespace) -> int:
    from .param_tool import set_armed

    print(f"{args.node}: {set_armed(args.node, args.armed)}", file=sys.stderr)
    return 0
