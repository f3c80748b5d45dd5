"""`croprow bench graph` runs the real nodes and reports what the issue asks for (figures are not judged)."""
import json
import math
import os
import subprocess

import pytest

from croprow_perception.graph_bench import bench_graph, latency_figures


@pytest.mark.parametrize("compressed", [False, True], ids=["rgb8", "jpeg"])
def test_bench_graph_measures_lines_and_commands(compressed):
    r = bench_graph(seconds=2.0, rate=10.0, domain_id=int(os.environ["ROS_DOMAIN_ID"]), compressed=compressed)
    assert abs(r["frames_sent"] - 20) <= 1
    assert r["lines"] > 0 and r["output_hz"] > 0
    assert math.isfinite(r["latency_ms_median"]) and r["latency_ms_median"] > 0
    assert r["latency_ms_p90"] >= r["latency_ms_median"]
    assert 0 < r["frames_processed_share"] <= 1
    assert "cmd_vel" in r["table"]


@pytest.mark.parametrize("compressed", [False, True], ids=["rgb8", "jpeg"])
def test_bench_graph_outside_publisher_is_a_process_on_stock_dds_settings(compressed):
    r = bench_graph(seconds=2.0, rate=10.0, domain_id=int(os.environ["ROS_DOMAIN_ID"]), compressed=compressed,
                    publisher="outside")
    assert r["publisher"] == "outside" and r["encoding"] == ("jpeg" if compressed else "rgb8")
    assert abs(r["frames_sent"] - 20) <= 1
    assert r["lines"] > 0 and 0 < r["frames_processed_share"] <= 1
    assert r["mean_bytes"] == 640 * 360 * 3 if not compressed else 10_000 < r["mean_bytes"] < 640 * 360 * 3
    assert "stock DDS settings" in r["table"]


@pytest.mark.parametrize("deserialize", [False, True], ids=["raw", "messages"])
def test_bench_transport_counts_what_reaches_a_bare_subscriber(deserialize):
    from croprow_perception.graph_bench import bench_transport

    r = bench_transport(seconds=1.5, rate=10.0, width=320, height=180, compressed=True, publisher="outside",
                        deserialize=deserialize, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    assert abs(r["frames_sent"] - 15) <= 1
    assert 0 < r["received"] <= r["frames_sent"]  # small JPEGs: the transport loses none here, but no claim
    assert 0 < r["latency_ms_median"] < 5000


def test_stand_in_driver_runs_without_croprows_dds_settings():
    from croprow_perception.camera_standin import stock_environment

    env = stock_environment(dict(os.environ, ROS_DOMAIN_ID="7"))
    assert not {"FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                "ROS_AUTOMATIC_DISCOVERY_RANGE"} & set(env)
    assert env["ROS_DOMAIN_ID"] == "7"


def test_bench_graph_cli_prints_json(python):
    out = subprocess.run([python, "-m", "croprow_msgs_py.cli", "bench", "graph", "--seconds", "1", "--rate", "10",
                          "--json"], capture_output=True, text=True, timeout=120, check=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert {"latency_ms_median", "output_hz", "backlog", "line_gap_ms_max"} <= set(result)


class _Stamped:
    def __init__(self, t: float) -> None:
        from builtin_interfaces.msg import Time

        self.header = type("Header", (), {"stamp": Time(sec=int(t), nanosec=int(t % 1 * 1e9))})()


@pytest.mark.filterwarnings("error")
def test_latency_figures_without_lines_are_nan_not_warnings():
    r = latency_figures([], [(1.0, None)], sent=30, seconds=1.0)
    assert r["lines"] == 0 and r["frames_processed_share"] == 0.0
    assert math.isnan(r["line_gap_ms_max"]) and math.isnan(r["latency_ms_median"])
    one = latency_figures([(1.0, _Stamped(0.95))], [(1.01, None)], sent=30, seconds=1.0)
    assert math.isnan(one["line_gap_ms_max"]) and one["latency_ms_median"] == pytest.approx(60.0)
