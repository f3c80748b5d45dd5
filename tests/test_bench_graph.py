"""`croprow bench graph` runs the real nodes and reports what the issue asks for (figures are not judged)."""
import json
import math
import os
import subprocess

import pytest

from croprow_perception.graph_bench import bench_graph


@pytest.mark.parametrize("compressed", [False, True], ids=["rgb8", "jpeg"])
def test_bench_graph_measures_lines_and_commands(compressed):
    r = bench_graph(seconds=2.0, rate=10.0, domain_id=int(os.environ["ROS_DOMAIN_ID"]), compressed=compressed)
    assert abs(r["frames_sent"] - 20) <= 1
    assert r["lines"] > 0 and r["output_hz"] > 0
    assert math.isfinite(r["latency_ms_median"]) and r["latency_ms_median"] > 0
    assert r["latency_ms_p90"] >= r["latency_ms_median"]
    assert 0 < r["frames_processed_share"] <= 1
    assert "cmd_vel" in r["table"]


def test_bench_graph_cli_prints_json(python):
    out = subprocess.run([python, "-m", "croprow_msgs_py.cli", "bench", "graph", "--seconds", "1", "--rate", "10",
                          "--json"], capture_output=True, text=True, timeout=120, check=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert {"latency_ms_median", "output_hz", "backlog", "line_gap_ms_max"} <= set(result)
