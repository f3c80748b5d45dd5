"""`croprow bench graph` runs the real nodes and reports what the issue asks for (figures are not judged)."""
import json
import math
import os
import subprocess

import pytest

from croprow_bringup.graph_bench import bench_graph, latency_figures

pytestmark = [pytest.mark.unit]


@pytest.mark.parametrize("compressed", [False, True], ids=["rgb8", "jpeg"])
@pytest.mark.graph
def test_bench_graph_measures_lines_and_commands(compressed):
    r = bench_graph(seconds=2.0, rate=10.0, domain_id=int(os.environ["ROS_DOMAIN_ID"]), compressed=compressed)
    assert abs(r["frames_sent"] - 20) <= 1
    assert r["lines"] > 0 and r["output_hz"] > 0
    assert math.isfinite(r["latency_ms_median"]) and r["latency_ms_median"] > 0
    assert r["latency_ms_p90"] >= r["latency_ms_median"]
    assert 0 < r["frames_processed_share"] <= 1
    assert "cmd_vel" in r["table"]


@pytest.mark.parametrize("compressed", [False, True], ids=["rgb8", "jpeg"])
@pytest.mark.graph
def test_bench_graph_outside_publisher_is_a_process_on_stock_dds_settings(compressed):
    # raw frames at 320x180 (169 KB): they fit stock FastDDS's 512 KB shared-memory segment, so what is
    # tested is the bench, not the stock transport's loss of larger raw frames (CI run 19: 640x360 rgb8
    # lost every frame of the 1.5 s CPU window, perception used 0.00 cores; robot_path README section 1)
    width, height = (640, 360) if compressed else (320, 180)
    r = bench_graph(seconds=2.0, rate=10.0, domain_id=int(os.environ["ROS_DOMAIN_ID"]), compressed=compressed,
                    publisher="outside", width=width, height=height)
    assert r["publisher"] == "outside" and r["encoding"] == ("jpeg" if compressed else "rgb8")
    assert (r["width"], r["height"]) == (width, height)
    assert abs(r["frames_sent"] - 20) <= 1
    assert r["lines"] > 0 and 0 < r["frames_processed_share"] <= 1
    assert r["mean_bytes"] == width * height * 3 if not compressed else 10_000 < r["mean_bytes"] < width * height * 3
    assert "stock DDS settings" in r["table"]
    cpu = r["cpu"]  # where the CPU went: each process's cores and the machine's shares
    assert 0 < cpu["perception_cores"] <= cpu["cores"] and 0 < cpu["driver_cores"] <= cpu["cores"]
    assert cpu["busy"] + cpu["idle"] + cpu["steal"] == pytest.approx(1.0)
    assert "CPU cores used: perception" in r["table"] and "(steal)" in r["table"]
    assert cpu["host"] and f"[{cpu['host']}]" in r["table"]  # the figures name the machine that gave them


def test_cpu_shares_from_two_proc_stat_readings():
    from croprow_perception.evaluation.cpu import machine_shares, parse_proc_stat

    before = parse_proc_stat("cpu  100 0 50 800 50 0 0 0 0 0\ncpu0 1 2 3 4\n")
    after = parse_proc_stat("cpu  160 0 70 850 50 0 0 70 0 0\nintr 5\n")
    assert machine_shares(before, after) == pytest.approx({"busy": 0.4, "idle": 0.25, "steal": 0.35})
    assert parse_proc_stat("cpu 1 2 3 4\n")["steal"] == 0  # old kernels list fewer fields
    with pytest.raises(ValueError, match="no aggregate"):
        parse_proc_stat("cpu0 1 2 3 4\n")


def test_the_host_is_named_with_its_widest_vector_instructions():
    from croprow_perception.evaluation.cpu import describe, parse_cpuinfo

    two = ("processor\t: 0\nmodel name\t: AMD EPYC  7B13\nflags\t\t: fpu sse4_2 avx fma avx2\n\n"
           "processor\t: 1\nmodel name\t: AMD EPYC  7B13\nflags\t\t: fpu\n")
    assert parse_cpuinfo(two) == "AMD EPYC 7B13, AVX2"
    assert parse_cpuinfo("model name: Intel Xeon @ 2.00GHz\nflags: avx avx2 avx512f avx512bw\n") == \
        "Intel Xeon @ 2.00GHz, AVX-512"
    assert parse_cpuinfo("model name: ARM Neoverse\nflags: fp asimd\n") == "ARM Neoverse"
    assert parse_cpuinfo("processor: 0\n") is None  # no model name (some ARM kernels): not guessed
    line = describe({"cores": 2, "host": "AMD EPYC, AVX2", "busy": 0.5, "idle": 0.5, "steal": 0.0, "x_cores": 1.0})
    assert line.endswith("(steal) [AMD EPYC, AVX2]")
    line = describe({"cores": 2, "host": "AMD EPYC, AVX2", "busy": 0.5, "idle": 0.5, "steal": 0.0, "x_cores": 1.0,
                     "reference_ms": [19.6, 35.2]})
    assert line.endswith("[AMD EPYC, AVX2]; a reference Python loop 20 → 35 ms (the machine's speed, start → end)")


def test_the_meter_times_the_machine_at_both_ends():
    from croprow_perception.evaluation.cpu import CpuMeter

    start, end = CpuMeter({"me": os.getpid()}).read()["reference_ms"]
    assert 0 < start < 1000 and 0 < end < 1000


@pytest.mark.parametrize("deserialize", [False, True], ids=["raw", "messages"])
@pytest.mark.graph
def test_bench_transport_counts_what_reaches_a_bare_subscriber(deserialize):
    from croprow_bringup.graph_bench import bench_transport

    r = bench_transport(seconds=1.5, rate=10.0, width=320, height=180, compressed=True, publisher="outside",
                        deserialize=deserialize, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    assert abs(r["frames_sent"] - 15) <= 1
    assert 0 < r["received"] <= r["frames_sent"]  # small JPEGs: the transport loses none here, but no claim
    assert 0 < r["latency_ms_median"] < 5000


def test_stand_in_driver_runs_without_croprows_dds_settings():
    from croprow_bringup.camera_standin import stock_environment

    env = stock_environment(dict(os.environ, ROS_DOMAIN_ID="7"))
    assert not {"FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE",
                "ROS_AUTOMATIC_DISCOVERY_RANGE"} & set(env)
    assert env["ROS_DOMAIN_ID"] == "7"


@pytest.mark.graph
def test_bench_graph_cli_prints_json(python):
    out = subprocess.run([python, "-m", "croprow_bringup.cli", "bench", "graph", "--duration", "1", "--rate", "10",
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
