"""Publish a bag into the live graph with its original timing (our ``ros2 bag play``)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from croprow_msgs_py.bags import IMAGE_TOPIC_RULE, BagError, open_reader, select_connections
from croprow_msgs_py.plugins import renamed

DISCOVERY_SETTLE = 0.5  # s after the publisher sees its subscribers, before the first message


def parse_remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not old or not new:
            raise BagError(f"remap {item!r} must look like /old:=/new")
        out[old] = new
    return out


def _wait_for_subscribers(pubs: dict, wanted: list[str] | None, timeout: float) -> None:
    """Until each publisher of ``wanted`` topics (all when None) has a subscriber, ``timeout`` at most,
    then DISCOVERY_SETTLE s more: the subscriber's side of the match can lag the publisher's."""
    chosen = [p for p in pubs.values() if wanted is None or p.topic_name in wanted]
    end = time.monotonic() + timeout
    while time.monotonic() < end and not all(p.get_subscription_count() for p in chosen):
        time.sleep(0.05)
    time.sleep(min(DISCOVERY_SETTLE, timeout))


CLOCK_PERIOD = 0.025  # s of wall time between /clock messages while the bag is quiet (ros2 bag play: 40 Hz)


def _stamp(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def replay(bag: Path, rate: float = 1.0, loop: bool = False, clock: bool = False, topics: list[str] | None = None,
           remap: dict[str, str] | None = None, start_delay: float = 2.0, log=sys.stderr,
           wait_for: list[str] | None = None, image_topic: str | None = None) -> int:
    """Publish every message of ``bag`` (optionally only ``topics``) in bag time order; returns the number
    published. ``image_topic``: play what ``croprow launch replay`` plays (bag_tools.replay_plan: that image
    and the sensors); "auto" chooses the image as bags.choose_image_topic does.

    ``clock``: /clock carries the bag time (receive stamps) of each message, and the time in between
    every CLOCK_PERIOD s, so that nodes on use_sim_time run their timers and staleness on bag time.
    Topics that are not played (not wanted, or their type is not installed here) are named in one line.

    Before the first message it waits up to ``start_delay`` s for subscribers of ``wait_for`` (default:
    every replayed topic): on a busy 2-core machine discovery took over 2 s and the first frames of a
    replay went to nobody.
    """
    from rclpy.executors import ExternalShutdownException
    from rosgraph_msgs.msg import Clock

    from croprow_msgs_py import names, qos
    from croprow_msgs_py.bags import bag_info, upgrade_of
    from croprow_msgs_py.errors import DataError
    from croprow_msgs_py.probe import Probe

    from .bag_tools import replay_plan
    from .msgtypes import UnknownTypeError, get_message

    if rate <= 0:
        raise BagError("--speed must be > 0")
    remap = remap or {}
    skipped: list[str] = []
    if image_topic:
        plan = replay_plan(bag_info(bag)["topics"], None if image_topic == "auto" else image_topic, bag)
        topics = [t for t in plan.topics if not topics or t in topics]
        skipped += plan.skipped
    reader = open_reader(bag)
    probe = Probe("croprow_bag_replay")
    published = 0
    try:
        conns = select_connections(reader, topics)
        pubs = {}
        missing_types: dict[str, str] = {}
        # an old bag's lines (PolygonStamped) and mission states (JSON Strings) go out as the typed messages,
        # the types the live nodes and tools hear
        upgraded = {c.id: u for c in conns if (u := upgrade_of(c.topic, c.msgtype)) is not None}
        undecodable: dict[str, int] = {}
        for c in conns:
            try:
                cls = get_message(upgraded[c.id].new_type if c.id in upgraded else c.msgtype)
            except UnknownTypeError:
                missing_types[c.topic] = c.msgtype
                continue
            is_image = c.msgtype.startswith("sensor_msgs/msg/") and "Image" in c.msgtype
            # sent once and latched (the live publishers' QoS, which their subscribers ask for): tf2's static
            # transforms, the mission state, the simulated field
            latched = c.topic.endswith("tf_static") or c.topic in (names.MISSION, names.SIM_FIELD)
            profile = qos.CAMERA_PUB if is_image else qos.LATCHED if latched else qos.RESULT
            pubs[c.id] = probe.node.create_publisher(cls, remap.get(c.topic, c.topic), profile)
        if skipped or missing_types:
            parts = [f"{len(skipped)} topic(s) croprow does not replay: {', '.join(skipped)}"] if skipped else []
            if missing_types:
                parts.append(f"{len(missing_types)} topic(s) whose type is not installed here: "
                             + ", ".join(f"{t} [{ty}]" for t, ty in sorted(missing_types.items())))
            print(f"replay: skipped {'; '.join(parts)}", file=log)
        if not pubs:
            raise BagError("nothing to publish")
        clock_pub = probe.node.create_publisher(Clock, names.CLOCK, qos.RESULT) if clock else None
        _wait_for_subscribers(pubs, [remap.get(t, t) for t in wait_for] if wait_for else None, start_delay)
        wanted = [c for c in conns if c.id in pubs]
        while True:
            t_bag0 = None
            t_wall0 = time.monotonic()
            for conn, stamp, data in reader.messages(connections=wanted):
                if not probe.context.ok():
                    return published
                if t_bag0 is None:
                    t_bag0 = stamp
                due = t_wall0 + (stamp - t_bag0) / 1e9 / rate
                while (delay := due - time.monotonic()) > 0:
                    if clock_pub is None:
                        time.sleep(delay)
                        break
                    time.sleep(min(delay, CLOCK_PERIOD))
                    if due - time.monotonic() > 0:  # the bag is quiet: its time goes on
                        now = t_bag0 + int((time.monotonic() - t_wall0) * rate * 1e9)
                        clock_pub.publish(Clock(clock=_stamp(min(now, stamp))))
                if clock_pub is not None:
                    clock_pub.publish(Clock(clock=_stamp(stamp)))
                if conn.id in upgraded:
                    try:
                        data = upgraded[conn.id].convert(data)
                    except DataError:
                        undecodable[conn.topic] = undecodable.get(conn.topic, 0) + 1
                        continue
                pubs[conn.id].publish(bytes(data))
                published += 1
            if not loop:
                break
        for topic, n in sorted(undecodable.items()):
            print(f"replay: skipped {n} {topic} message(s) that do not decode", file=log)
        time.sleep(0.5)  # let the last messages leave
        return published
    except (KeyboardInterrupt, ExternalShutdownException):
        return published
    finally:
        reader.close()
        probe.close()


def main(argv: list[str] | None = None) -> int:
    """The replay node of ``croprow launch replay`` and ``ros2 run croprow_bringup replay_node``: one
    ``croprow: …`` line on a bad bag."""
    from rclpy.utilities import remove_ros_args

    ap = argparse.ArgumentParser(prog="croprow bag replay")
    add_replay_args(ap)
    # ros2 launch / ros2 run may append --ros-args …; the replay's own participant takes no ROS arguments
    args = ap.parse_args(remove_ros_args(sys.argv)[1:] if argv is None else argv)
    try:
        return run_replay(args)
    except BagError as exc:
        print(f"croprow: {exc}", file=sys.stderr)
        return 2


def add_replay_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("bag", type=Path)
    ap.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1: as recorded)")
    renamed(ap, "--rate", "--speed")
    ap.add_argument("--loop", action="store_true", help="play the bag again and again (else stop at its end)")
    ap.add_argument("--clock", action="store_true",
                    help="publish /clock from the bag's time, also between messages (for nodes on use_sim_time)")
    ap.add_argument("--topics", nargs="+", default=None, help="only these topics (default: every topic)")
    ap.add_argument("--image-topic", default=None, metavar="TOPIC",
                    help="play what 'croprow launch replay' plays: this image topic ('auto': " + IMAGE_TOPIC_RULE
                         + ") with the camera_info, IMU, TF and odometry topics, nothing else")
    ap.add_argument("--remap", nargs="+", default=[], metavar="OLD:=NEW")
    ap.add_argument("--start-delay", type=float, default=2.0, help="at most this many seconds to wait for subscribers")
    ap.add_argument("--wait-for", nargs="+", default=None, metavar="TOPIC",
                    help="topics whose subscribers to wait for (default: every replayed topic)")


def run_replay(args: argparse.Namespace) -> int:
    if args.start_delay < 0:
        raise BagError("--start-delay must be >= 0")
    n = replay(args.bag, args.speed, args.loop, args.clock, args.topics, parse_remaps(args.remap), args.start_delay,
               wait_for=args.wait_for, image_topic=args.image_topic)
    print(f"published {n} messages from {args.bag}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
