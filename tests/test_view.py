"""`croprow view` from outside: a WebSocket client (as Foxglove is) sees the channels and gets data."""
import asyncio
import json
import socket
import struct
import time

import numpy as np
import pytest
from conftest import ROOT
from sensor_msgs.msg import Image

from croprow_bringup.launcher import NodeSpec
from croprow_bringup.session import GraphSession
from croprow_bringup.view import CH_ANNOTATIONS, CH_CAMERA, CH_LINE, CH_OVERLAY, CHANNELS, layout_json, layout_topics
from croprow_msgs_py import names, qos
from croprow_msgs_py.image_conv import numpy_to_image
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import encode_line, line_message_type

pytestmark = [pytest.mark.graph]

websockets = pytest.importorskip("websockets")
LAYOUT = ROOT / "docs" / "foxglove" / "croprow_layout.json"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _line(sec, nsec):
    return CropRowLine(sec, nsec, names.CAMERA_OPTICAL_FRAME, 640, 360, True, 300.0, 330.0, 0.8,
                       row_offset_m=0.05, row_heading_rad=0.02, row_curvature=0.01, curve_confidence=0.9,
                       curve_near_m=1.2, curve_far_m=7.0, curve_px=((330.0, 359.0), (310.0, 100.0)))


async def _client(port: int, want: tuple[str, ...], timeout: float) -> tuple[dict, dict]:
    """Connect, read the advertised channels, subscribe ``want``, return (channels, first payload per topic)."""
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                  max_size=None) as ws:
        channels, got, subscribed = {}, {}, {}
        end = time.monotonic() + timeout
        while time.monotonic() < end and len(got) < len(want):
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
                    subs = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(want)
                            if t in channels and t not in subscribed.values()]
                    subscribed.update({s["id"]: want[s["id"]] for s in subs})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame[0] == 1:  # message data: opcode, subscription id (u32), log time (u64), payload
                sub_id, = struct.unpack_from("<I", frame, 1)
                got.setdefault(subscribed[sub_id], frame[13:])
        return channels, got


def test_view_serves_channels_a_websocket_client_receives_image_and_line():
    port = _free_port()
    view = NodeSpec("view", "croprow_bringup.cli", args=["view", "--port", str(port), "--image-rate", "30"])
    with GraphSession([view]) as session:
        probe = session.probe("croprow_test_view")
        cam = probe.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
        overlay = probe.node.create_publisher(Image, names.OVERLAY, qos.CAMERA_PUB)
        lines = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        session.wait_until(lambda: cam.get_subscription_count() > 0 and lines.get_subscription_count() > 0, 60,
                           "the view to subscribe")
        frame = np.zeros((360, 640, 3), np.uint8)
        frame[:, 300:340] = (30, 200, 40)
        stop = False

        async def publish():
            while not stop:
                now = probe.node.get_clock().now().to_msg()
                cam.publish(numpy_to_image(frame, "rgb8", now, names.CAMERA_OPTICAL_FRAME))
                overlay.publish(numpy_to_image(frame[::-1].copy(), "rgb8", now, names.CAMERA_OPTICAL_FRAME))
                lines.publish(encode_line(_line(now.sec, now.nanosec)))
                await asyncio.sleep(0.1)

        async def run():
            nonlocal stop
            task = asyncio.create_task(publish())
            try:
                return await _client(port, (CH_CAMERA, CH_OVERLAY, CH_LINE, CH_ANNOTATIONS), 30.0)
            finally:
                stop = True
                await task

        channels, got = asyncio.run(run())
        session.check()
    assert set(CHANNELS) <= set(channels), sorted(set(CHANNELS) - set(channels))
    assert channels[CH_CAMERA]["schemaName"] == "foxglove.CompressedImage"
    assert b"\xff\xd8\xff" in got[CH_CAMERA], "the camera channel carries a JPEG"
    assert b"\xff\xd8\xff" in got[CH_OVERLAY], "so does the overlay channel"
    record = json.loads(got[CH_LINE])
    assert record["found"] is True and record["lx1"] == 300.0 and record["row_offset_m"] == 0.05
    assert len(got[CH_ANNOTATIONS]) > 20
    # the committed layout is the one the code writes, and it only uses channels the view serves
    layout = json.loads(LAYOUT.read_text())
    assert LAYOUT.read_text() == layout_json(), "regenerate: croprow view --write-layout " + str(LAYOUT)
    assert layout_topics(layout) and layout_topics(layout) <= set(channels), layout_topics(layout) - set(channels)
