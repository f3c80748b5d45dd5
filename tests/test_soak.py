"""``croprow bench soak``: its verdict from figures, and a 2-minute soak of the real graph in the simulator."""
import json
import subprocess
import sys

import pytest

from croprow_sim.soak_metrics import SoakLimits, growth, parse_status, process_resources, verdict

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]


def _samples(rss, threads=None, fds=None, every_min=0.1):
    n = len(rss)
    threads = threads or [20] * n
    fds = fds or [30] * n
    return [{"t_min": k * every_min,
             "processes": {p: {"rss_mb": rss[k], "threads": threads[k], "fds": fds[k]}
                           for p in ("perception", "controller")}} for k in range(n)]


def _minute(k, lines=300, frames=300, stops=(), lateral=0.02, load=1.0):
    return {"minute": k, "frames": frames, "lines": lines, "lines_per_s": lines / 60, "stops": list(stops),
            "lateral_max_m": lateral, "load_avg": load}


def test_proc_status_gives_rss_and_threads_and_this_process_is_read():
    assert parse_status("Name:\tpython\nVmRSS:\t  204800 kB\nThreads:\t7\n") == {"rss_mb": 200.0, "threads": 7}
    with pytest.raises(ValueError):
        parse_status("Name:\tpython\n")
    import os

    mine = process_resources(os.getpid())
    assert mine["rss_mb"] > 10 and mine["threads"] >= 1 and mine["fds"] >= 3
    assert process_resources(2**22 + 7) is None  # beyond pid_max: no such process


def test_flat_noisy_figures_pass_and_the_warmup_is_left_out():
    rss = [300, 340, 360, 365] + [366 + (k % 3) for k in range(26)]  # fills up in the first 0.4 min, then flat
    minutes = [_minute(1), _minute(2), _minute(3)]
    v = verdict(minutes, _samples(rss), SoakLimits(warmup_min=1.0))
    assert v["passed"], v["failures"]
    assert abs(v["growth"]["perception"]["rss_mb"]["slope_per_min"]) < 1.0
    assert not verdict(minutes, _samples(rss), SoakLimits(warmup_min=0.0))["passed"]  # the filling counts


def test_growth_of_rss_threads_or_fds_fails_with_a_line_naming_it():
    n = 30
    grows = [300 + 3.0 * k * 0.1 for k in range(n)]  # 3 MB/min
    minutes = [_minute(1), _minute(2), _minute(3)]
    v = verdict(minutes, _samples(grows), SoakLimits())
    assert not v["passed"]
    assert any(f.startswith("perception RSS grew 3.00 MB/min") for f in v["failures"])
    assert growth(_samples(grows), 1.0)["perception"]["rss_mb"]["slope_per_min"] == pytest.approx(3.0)
    fds = [30 + k // 5 for k in range(n)]  # one more open file every half minute
    v = verdict(minutes, _samples([300] * n, fds=fds), SoakLimits())
    assert any("perception open fds grew" in f for f in v["failures"]), v["failures"]
    threads = [20 + k // 5 for k in range(n)]
    v = verdict(minutes, _samples([300] * n, threads=threads), SoakLimits(threads_per_min=5))
    assert v["passed"], v["failures"]  # within a generous limit


def test_a_silent_minute_a_falling_rate_a_stop_or_leaving_the_row_fail():
    flat = _samples([300] * 30)
    limits = SoakLimits()
    assert verdict([_minute(1), _minute(2)], flat, limits)["passed"]
    cases = {"minute 2: no frame answered": [_minute(1), _minute(2, lines=0)],
             "the rate fell": [_minute(1), _minute(2, lines=150)],
             "the rate fell: 2.5 answered frames/s in the last minute, 5.0 in the first (50%; limit 70%; the "
             "machine's load average 1.0 → 9.5)": [_minute(1), _minute(2, lines=150, load=9.5)],
             "the controller stopped STALE ×2, LOST ×1": [_minute(1, stops=["STALE", "LOST"]),
                                                          _minute(2, stops=["STALE"])],
             "the robot left its row: 0.45 m": [_minute(1), _minute(2, lateral=0.45)]}
    for line, minutes in cases.items():
        v = verdict(minutes, flat, limits)
        assert not v["passed"] and any(f.startswith(line) for f in v["failures"]), (line, v["failures"])
    assert verdict([_minute(1), _minute(2, lines=150)], flat, SoakLimits(rate_drop=0.6))["passed"]
    missing = [{"t_min": 0.1 * k, "processes": {"perception": None, "controller": None}} for k in range(5)]
    assert "no resource samples of the perception process" in verdict([_minute(1)], missing, limits)["failures"]


@pytest.mark.parametrize("curvature", [0.0, 0.03], ids=["straight", "curved"])
@pytest.mark.sim
def test_rewinding_keeps_the_robot_on_its_row_and_the_odometry_going_on(curvature):
    from croprow_sim.scenario import load_scenario
    from croprow_sim.simulation import Simulation

    sim = Simulation(load_scenario(None, [f"field.curvature={curvature}"]), render=False)
    sim.reset(0.0, 0.05, 4.0)
    sim.command(0.4, 0.02)
    for _ in range(200):
        sim.step(1 / 30)
    s = sim.robot.state
    before, odom, t, odo = sim.truth(), (s.x - sim.start[0], s.y - sim.start[1]), sim.time, sim.odometer
    x = s.x
    sim.rewind(2.0)
    after = sim.truth()
    assert sim.robot.state.x == pytest.approx(x - 2.0)
    assert (after.heading_error, after.lateral) == pytest.approx((before.heading_error, before.lateral), abs=1e-9)
    assert after.distance == pytest.approx(before.distance)
    assert (sim.time, sim.odometer) == (t, odo)
    s = sim.robot.state
    assert (s.x - sim.start[0], s.y - sim.start[1]) == pytest.approx(odom, abs=1e-9)


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.sim
def test_a_two_minute_soak_keeps_driving_answering_and_steady(tmp_path):
    """The armed graph drives a looped row (1.5 m, so the robot is moved back several times) for two
    minutes: every minute has answered frames, the controller never stops, nothing grows beyond limits
    generous enough for a busy machine, and the report says so."""
    out = tmp_path / "soak"
    res = subprocess.run(CROPROW + ["bench", "soak", "--duration", "120", "--out", str(out),
                                    "--set", "field.row_length=1.5", "--limit-rss-mb-per-min", "30",
                                    "--limit-threads-per-min", "3", "--limit-fds-per-min", "3",
                                    "--limit-rate-drop", "0.9"],
                         capture_output=True, text=True, timeout=900)
    assert (out / "soak.json").is_file(), res.stderr[-3000:]
    r = json.loads((out / "soak.json").read_text())
    minutes = r["minutes"]
    assert [m["minute"] for m in minutes] == [1, 2]
    for m in minutes:
        # a frame published as a minute ends is answered in the next: a minute may count one line more
        assert m["lines"] > 0 and m["frames"] > 0 and 0.5 < m["answered"] <= (m["frames"] + 1) / m["frames"], m
        assert 0 < m["latency_ms_p50"] <= m["latency_ms_p90"] <= m["latency_ms_p99"]
        assert m["driven_m"] > 0.1 and m["stops"] == [] and m["load_avg"] > 0, m
        for name in ("perception", "controller"):
            p = m["processes"][name]
            assert p["rss_mb"] > 20 and p["threads"] >= 2 and p["fds"] >= 3
    assert sum(m["row_loops"] for m in minutes) >= 1  # the row was looped, the robot drove on
    assert r["verdict"]["passed"], r["verdict"]["failures"]
    assert res.returncode == 0 and "croprow bench soak: PASS" in res.stderr, res.stderr[-3000:]
    assert "minute 2/2:" in res.stderr and "| 2 |" in (out / "soak.md").read_text()
    assert (out / "graph.log").stat().st_size > 0
