"""``croprow experiment endurance``: whole fields one after another, each drawn from a distribution (YAML),
driven serpentine with headland turns in the fast loop (``fastloop``) until ``--km`` are driven, counting
the interventions a person would have made, and putting the robot back as they would.

Interventions (one at most per frame, checked in this order):

* ``wrong_row``: the base is in a crop row's extent, clearly in a row (a quarter spacing from its centre
  line) that is not the one it should be in (after a turn: the next of the serpentine);
* ``departure``: a wheel on a crop row — a crop row's centre line under a tyre (``RobotParams.track``,
  ``TYRE_WIDTH``) within the row's sown extent — or the base beyond the field (headland + 1 m);
* ``row_end_stop``: the mission stopped at a row's end outside −0.2…+0.5 m of its last plant;
* ``no_progress``: the robot neither moved 5 cm nor turned 5° in 10 s of driving (a stop that no row
  will lift: a lost row, a turn that ends in nothing).

After each the robot is put back on the row it should be in, heading along it, at rest: a metre back
along the row from where it was (with at least ``PUT_BACK_AHEAD`` m of row left, else where that
much is left), or at the start of the next row when the row it was on is done (a bad row-end stop,
an incident in the headland); its controller is armed afresh for the rows left, turning to the side
the serpentine goes next. The third intervention on one row is its last: the person drives the rest
of that row by hand and puts the robot at the start of the next. Distance is the simulator's odometer
(the robot's own wheels); carrying it back, or driving it by hand, adds none.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from croprow_msgs_py.config import read_mapping
from croprow_msgs_py.errors import ConfigError
from croprow_sim.field_metrics import HALF_LENGTH
from croprow_sim.scenario import SCENARIO_DIR, ScenarioError, from_dict, load_scenario

ENDURANCE_DIR = SCENARIO_DIR / "endurance"
KINDS = ("departure", "wrong_row", "row_end_stop", "no_progress")
STOP_WINDOW = (-0.2, 0.5)  # m past the row's last plant where a row-end stop is acceptable
TYRE_WIDTH = 0.12  # m, a Husky A200 tyre (its 330 mm wheels are ≈ 12 cm wide)
NO_PROGRESS_S = 10.0
PUT_BACK_BEHIND = 1.0  # m back along the row from where the robot was
PUT_BACK_AHEAD = 3.0  # m of row at least left ahead of the robot put back (it must see the end come)
ENTRY_INTO_ROW = 0.3  # m into the next row where a robot is put at its start
MAX_ON_ROW = 3  # interventions on one row after which the person drives the rest of it by hand
GIF_FRAMES = 40  # camera frames before an intervention kept for its GIF (4 s at 10 Hz)
SECTIONS = ("field", "camera", "robot")


# --- the distribution ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    """Fields to draw: a base scenario, per-key draws (``draw_value``) and rows per field."""

    name: str
    base: str
    draws: dict  # section → key → spec
    rows: object  # spec of the rows per field

    def sample(self, seed: int, index: int) -> tuple[dict, int]:
        """The scenario (as a dict) and rows of field ``index`` of a run with ``seed``."""
        rng = np.random.default_rng([seed, index])
        data = load_scenario(self.base).to_dict()
        for sec, keys in self.draws.items():
            for key, spec in keys.items():
                data[sec][key] = draw_value(spec, rng)
        data["field"]["seed"] = int(rng.integers(0, 2 ** 31 - 1))
        rows = int(draw_value(self.rows, rng))
        data["field"]["row_count"] = max(int(data["field"].get("row_count", 0)), 2 * rows + 3)
        data["name"] = f"{self.name}-{index}"
        return data, rows


def draw_value(spec, rng):
    """A value from its spec: a scalar is itself; [lo, hi] is uniform between them (integers when both are);
    [[lo…], [hi…]] uniform per element; {choice: [a, b, …]} one of them."""
    if isinstance(spec, dict):
        return spec["choice"][int(rng.integers(len(spec["choice"])))]
    if isinstance(spec, list) and len(spec) == 2 and all(isinstance(v, list) for v in spec):
        return [float(rng.uniform(a, b)) for a, b in zip(*spec)]
    if isinstance(spec, list) and len(spec) == 2:
        lo, hi = spec
        if isinstance(lo, int) and isinstance(hi, int) and not isinstance(lo, bool):
            return int(rng.integers(lo, hi + 1))
        return float(rng.uniform(lo, hi))
    return spec


def _check_spec(spec, where: str) -> None:
    if isinstance(spec, dict):
        if set(spec) != {"choice"} or not isinstance(spec["choice"], list) or not spec["choice"]:
            raise ConfigError(f"{where}: a mapping must be {{choice: [a, b, …]}}")
    elif isinstance(spec, list):
        nested = len(spec) == 2 and all(isinstance(v, list) for v in spec)
        flat = len(spec) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec)
        if not (nested or flat):
            raise ConfigError(f"{where}: a list must be a range [lo, hi] or [[lo, …], [hi, …]]")
        if flat and spec[0] > spec[1] or nested and any(a > b for a, b in zip(*spec)):
            raise ConfigError(f"{where}: a range's low end is above its high end")


def load_distribution(path: str | Path) -> Distribution:
    """Read an endurance YAML (a bare name: croprow_sim/scenarios/endurance/NAME.yaml); every field it
    can draw is checked on two draws of its ranges' ends."""
    p, data = read_mapping(path, ENDURANCE_DIR, "endurance fields file", "base, rows_per_field, " + ", ".join(SECTIONS))
    unknown = set(data) - {"name", "base", "rows_per_field", *SECTIONS}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {', '.join(sorted(unknown))} "
                          f"(known: name, base, rows_per_field, {', '.join(SECTIONS)})")
    draws = {}
    for sec in SECTIONS:
        keys = data.get(sec) or {}
        if not isinstance(keys, dict):
            raise ConfigError(f"{p}: {sec} must be a mapping of keys to values, ranges or choices")
        for key, spec in keys.items():
            _check_spec(spec, f"{p}: {sec}.{key}")
        draws[sec] = keys
    rows = data.get("rows_per_field", 2)
    _check_spec(rows, f"{p}: rows_per_field")
    dist = Distribution(str(data.get("name", p.stem)), str(data.get("base", "field")), draws, rows)
    try:
        for k in range(4):  # a few draws: each key's values are checked by the scenario's own validation
            sc, n = dist.sample(0, k)
            from_dict(sc, where=f"{p} (a drawn field)")
            if n < 1:
                raise ConfigError(f"{p}: rows_per_field must be at least 1")
            if from_dict(sc).field.row_extension > 0:
                raise ConfigError(f"{p}: the fields' rows must end (field.row_extension 0)")
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from None
    return dist


# --- the confidence interval -----------------------------------------------------------------------
def _poisson_cdf(n: int, lam: float) -> float:
    """P(X ≤ n) for X ~ Poisson(lam)."""
    if n < 0:
        return 0.0
    term = total = math.exp(-lam)
    for k in range(1, n + 1):
        term *= lam / k
        total += term
    return min(total, 1.0)


def _solve(f, lo: float, hi: float) -> float:
    """The root of a decreasing ``f`` in [lo, hi], by bisection."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def poisson_interval(n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) interval of a Poisson mean with ``n`` events observed: the χ² (Gamma) quantiles
    χ²(α/2, 2n)/2 and χ²(1−α/2, 2n+2)/2."""
    a = (1 - level) / 2
    hi_bound = 10.0 * n + 50.0
    upper = _solve(lambda lam: _poisson_cdf(n, lam) - a, 0.0, hi_bound)
    lower = 0.0 if n == 0 else _solve(lambda lam: a - (1 - _poisson_cdf(n - 1, lam)), 0.0, hi_bound)
    return lower, upper


def km_per_intervention(km: float, n: int, level: float = 0.95) -> dict:
    """Point estimate and interval of km per intervention (inf where no intervention bounds it)."""
    lo, hi = poisson_interval(n, level)
    return {"estimate": km / n if n else math.inf, "low": km / hi if hi > 0 else math.inf,
            "high": km / lo if lo > 0 else math.inf, "level": level}


# --- one field -------------------------------------------------------------------------------------
class _Watch:
    """Field ground truth and what the robot should be doing: the row, its direction, the turns made."""

    def __init__(self, fld, rows: int, start_row: int) -> None:
        self.fld = fld
        self.ends = np.array([fld.row_extent(i) for i in range(len(fld.row_offsets))])
        # a row whose every seed fell in a gap has no plants: its sown extent stands in (0 … row_length)
        empty = np.isnan(self.ends[:, 0])
        self.ends[empty] = (0.0, fld.params.row_length)
        self.rows = rows
        self.row, self.direction = start_row, 1
        self.rows_done = 0  # rows finished in this field (the mission's count restarts at each re-arm)
        self.lo, self.hi = float(np.nanmin(self.ends[:, 0])), float(np.nanmax(self.ends[:, 1]))

    def side(self) -> int:
        """+1: the serpentine's next turn is to the left (the first turn is; turn j follows row j + 1)."""
        return 1 if self.rows_done % 2 == 0 else -1

    def next_row(self) -> None:
        """The row is done: the serpentine's next row and direction."""
        side = 1 if (self.rows_done - 1) % 2 == 0 else -1
        self.row += side * self.direction
        self.direction = -self.direction

    def inside(self, r: int, x: float, margin: float = 0.0) -> bool:
        first, last = self.ends[r]
        return first + margin <= x <= last - margin

    def stop_error(self, x: float) -> float:
        first, last = self.ends[self.row]
        return float(x - last) if self.direction > 0 else float(first - x)

    def row_start(self, r: int, direction: int) -> float:
        first, last = self.ends[r]
        return first + ENTRY_INTO_ROW if direction > 0 else last - ENTRY_INTO_ROW


def _wheel_on_row(w: _Watch, x: float, y: float, yaw: float, track: float) -> int | None:
    """The crop row under a wheel, if one is."""
    for side in (1, -1):
        wx, wy = x - side * 0.5 * track * math.sin(yaw), y + side * 0.5 * track * math.cos(yaw)
        r = w.fld.nearest_row(wx, wy)
        off = abs(wy - float(w.fld.row_y(r, wx))) * math.cos(w.fld.row_heading(wx))
        if off < TYRE_WIDTH / 2 and w.inside(r, wx):
            return r
    return None


def check(w: _Watch, state: str, x: float, y: float, yaw: float, track: float, spacing: float) -> tuple | None:
    """(kind, detail) of an intervention the robot's pose calls for now, else None."""
    r, _, _, lat = w.fld.errors(x, y, yaw)
    if state in ("follow", "end_approach", "enter") and r != w.row and w.inside(r, x, 0.5) \
            and abs(lat) < spacing / 4:
        return "wrong_row", f"in row {r} instead of row {w.row}"
    wheel = _wheel_on_row(w, x, y, yaw, track)
    if wheel is not None:
        return "departure", f"a wheel on row {wheel} ({state}, {lat * 100:+.0f} cm off row {r})"
    reach = HALF_LENGTH
    hw = w.fld.params.headland_width
    if x + reach > w.hi + hw + 1.0 or x - reach < w.lo - hw - 1.0 \
            or abs(y - float(w.fld.row_y(w.row, x))) > 3 * spacing + hw:
        return "departure", f"left the field ({state})"
    return None


class Stillness:
    """Whether the robot has neither moved 5 cm nor turned 5° over the last ``NO_PROGRESS_S`` seconds."""

    def __init__(self) -> None:
        self._poses: deque = deque()  # (t, x, y, yaw), the oldest the newest at least NO_PROGRESS_S old

    def clear(self) -> None:
        self._poses.clear()

    def add(self, t: float, x: float, y: float, yaw: float) -> bool:
        p = self._poses
        p.append((t, x, y, yaw))
        # times are sums of camera periods: compared with a margin, or a window of exactly 10 s never fills
        while len(p) > 1 and t - p[1][0] >= NO_PROGRESS_S - 1e-6:
            p.popleft()
        t0, x0, y0, yaw0 = p[0]
        return t - t0 >= NO_PROGRESS_S - 1e-6 and math.hypot(x - x0, y - y0) < 0.05 \
            and abs(math.remainder(yaw - yaw0, 2 * math.pi)) < math.radians(5)


def put_back_x(w: _Watch, x: float) -> float:
    """Where along its row the robot is put back (``PUT_BACK_BEHIND``, ``PUT_BACK_AHEAD``)."""
    first, last = w.ends[w.row]
    d = w.direction
    x_put = x - d * PUT_BACK_BEHIND
    if d > 0:
        x_put = min(x_put, last - PUT_BACK_AHEAD)
        return max(x_put, first + ENTRY_INTO_ROW)
    x_put = max(x_put, first + PUT_BACK_AHEAD)
    return min(x_put, last - ENTRY_INTO_ROW)


def _gif(path: Path, frames: list) -> str:
    from .experiment import write_gif

    write_gif(path, frames, every=1, width=320)
    return path.name


def drive_endurance_field(loop, task: dict) -> dict:
    """One field of an endurance run (``task``: index, scenario, rows, out): its km, interventions and
    passes. A module-level function: the pool's workers run it."""
    from croprow_sim.field import generate_field

    from .fastloop import mission_params

    sc = from_dict(task["scenario"])
    rows = int(task["rows"])
    fld = generate_field(sc.field)
    t0, c0 = time.perf_counter(), time.process_time()
    trial = loop.trial(sc, 0.0, mission_params(rows, sc.field.headland_width))
    w = _Watch(fld, rows, trial.sim.row)
    x0 = w.row_start(w.row, 1)
    trial.place(x0, float(fld.row_y(w.row, x0)), fld.row_heading(x0))
    track, spacing = sc.robot.track, sc.field.row_spacing
    interventions, passes = [], []
    lat_pass, head_pass = [], []
    recent: deque = deque(maxlen=GIF_FRAMES)
    still = Stillness()
    mission_rows = 0  # the mission's own count since it was armed
    on_row = [0]  # interventions on the row now driven
    gif_dir = Path(task["out"]) / "interventions" if task.get("out") else None
    limit = int(task.get("max_frames") or (rows * (sc.field.row_length / 0.2 + 60) + 60) * sc.camera.rate)
    end_reason = "frame limit"

    def end_pass(interrupted: bool) -> None:
        nonlocal lat_pass, head_pass
        if lat_pass:
            a, h = np.abs(np.array(lat_pass)), np.degrees(np.abs(np.array(head_pass)))
            passes.append({"row": int(w.row), "frames": int(a.size), "interrupted": interrupted,
                           "xte_rms_cm": float(np.sqrt(np.mean(a ** 2)) * 100), "xte_max_cm": float(a.max() * 100),
                           "heading_rms_deg": float(np.sqrt(np.mean(h ** 2)))})
        lat_pass, head_pass = [], []

    def intervene(kind: str, detail: str, t: float, s, where: str) -> bool:
        """Count it, put the robot back (``where``: along its row; at the start of the row it should enter;
        at the start of the next row, the one it was on just finished); False when the field is over."""
        item = {"kind": kind, "detail": detail, "t": round(t, 2), "x": round(s.x, 3), "y": round(s.y, 3),
                "row": int(w.row), "km_in_field": trial.sim.odometer / 1000}
        if gif_dir is not None and recent:
            gif_dir.mkdir(parents=True, exist_ok=True)
            item["gif"] = _gif(gif_dir / f"field{task['index']:04d}_{len(interventions)}_{kind}.gif", list(recent))
        interventions.append(item)
        end_pass(True)
        on_row[0] += 1
        if where != "next" and on_row[0] >= MAX_ON_ROW:  # the same row again: the person drives it out
            item["detail"] += f"; the {MAX_ON_ROW}th on this row: the person drives the rest of it"
            w.rows_done += 1
            where = "next"
        if where == "next":
            on_row[0] = 0
            if w.rows_done >= rows:
                return False
            w.next_row()
        x_put = put_back_x(w, s.x) if where == "along" else w.row_start(w.row, w.direction)
        yaw = fld.row_heading(x_put) + (0.0 if w.direction > 0 else math.pi)
        trial.place(x_put, float(fld.row_y(w.row, x_put)), yaw)
        trial.arm(mission_params(rows - w.rows_done, sc.field.headland_width, w.side()))
        trial.stream.reset()
        still.clear()
        recent.clear()
        return True

    try:
        for _ in range(limit):
            st = trial.step()
            recent.append(trial.last_rgb)
            f, s, m = st.frame, trial.sim.robot.state, trial.mission
            x, y, yaw = f.x, f.y, f.yaw
            # a finished row: its stop judged, the next row expected
            if m.rows_done > mission_rows:
                mission_rows = m.rows_done
                err = w.stop_error(x)
                w.rows_done += 1
                on_row[0] = 0
                end_pass(False)
                if not STOP_WINDOW[0] <= err <= STOP_WINDOW[1]:
                    if not intervene("row_end_stop", f"stopped {err:+.2f} m past the last plant of row {w.row}",
                                     f.t, s, "next"):
                        end_reason = "rows done"
                        break
                    mission_rows = 0
                    continue
                if w.rows_done >= rows:
                    end_reason = "rows done"
                    break
                w.next_row()
                continue
            hit = check(w, f.state, x, y, yaw, track, spacing)
            if still.add(f.t, x, y, yaw) and hit is None:
                hit = ("no_progress", f"still for {NO_PROGRESS_S:g} s in {f.state}"
                                      + (f" ({st.stop})" if st.stop else ""))
            if hit is not None:
                # in the headland or at the start of the next row, the row the robot was on is done
                headland = f.state in ("turn", "at_end") or (f.state == "enter" and not w.inside(w.row, x, 0.5))
                if not intervene(*hit, f.t, s, "start" if headland or hit[0] == "wrong_row" else "along"):
                    end_reason = "rows done"
                    break
                mission_rows = 0
                continue
            if f.state in ("follow", "end_approach") and w.inside(w.row, x):
                r, _, he, lat = fld.errors(x, y, yaw)
                if r == w.row:
                    lat_pass.append(lat)
                    head_pass.append(he)
    finally:
        end_pass(True)
        km = trial.sim.odometer / 1000
        sim_s = trial.sim.time
        trial.close()
    p = sc.field
    return {"index": task["index"], "seed": p.seed, "rows": rows, "rows_done": w.rows_done, "km": km,
            "sim_s": sim_s, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "end": end_reason,
            "interventions": interventions, "passes": passes,
            "conditions": {"row_spacing": p.row_spacing, "curvature": p.curvature, "plant_height": p.plant_height,
                           "gap_probability": p.gap_probability, "weed_density": p.weed_density,
                           "headland_weeds": p.headland_weeds, "light_intensity": p.light_intensity,
                           "ground_roughness": p.ground_roughness, "row_length": p.row_length,
                           "mount_height": sc.camera.mount_height, "pitch_deg": sc.camera.pitch_deg,
                           "roll_deg": sc.camera.roll_deg},
            "overrides": task["scenario"]}


# --- the run ---------------------------------------------------------------------------------------
def _tasks(dist: Distribution, seed: int, out: Path, camera: dict):
    k = 0
    while True:
        sc, rows = dist.sample(seed, k)
        sc["camera"].update(camera)
        yield {"index": k, "scenario": sc, "rows": rows, "out": str(out)}
        k += 1


def summarise(fields: list[dict], km_target: float) -> dict:
    km = sum(f["km"] for f in fields)
    items = [i for f in fields for i in f["interventions"]]
    passes = [p for f in fields for p in f["passes"]]
    full = [p for p in passes if not p["interrupted"]]
    by_kind = {k: sum(i["kind"] == k for i in items) for k in KINDS}

    def rms(values):
        return float(np.sqrt(np.mean(np.square(values)))) if values else None

    worst = sorted(fields, key=lambda f: (-len(f["interventions"]),
                                          -max([p["xte_max_cm"] for p in f["passes"]] or [0.0])))[:5]
    return {"km_target": km_target, "km": km, "fields": len(fields), "rows": sum(f["rows_done"] for f in fields),
            "passes": len(passes), "interventions": len(items), "by_kind": by_kind,
            "km_per_intervention": km_per_intervention(km, len(items)),
            "xte_rms_cm": rms([p["xte_rms_cm"] for p in full]),
            "xte_max_cm": max([p["xte_max_cm"] for p in full], default=None),
            "xte_rms_cm_per_pass_p95": float(np.percentile([p["xte_rms_cm"] for p in full], 95)) if full else None,
            "heading_rms_deg": rms([p["heading_rms_deg"] for p in full]),
            "sim_s": sum(f["sim_s"] for f in fields), "cpu_s": sum(f["cpu_s"] for f in fields),
            "worst_fields": [{"index": f["index"], "seed": f["seed"], "interventions": len(f["interventions"]),
                              "xte_max_cm": max([p["xte_max_cm"] for p in f["passes"]] or [math.nan]),
                              "conditions": f["conditions"]} for f in worst]}


def _fmt(v, spec=".2f") -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    return format(v, spec)


def markdown(summary: dict, fields: list[dict], command: str) -> str:
    s = summary
    k = s["km_per_intervention"]
    lines = [f"# Endurance: {s['distribution']}", "", f"`{command}`", "",
             f"- driven: **{s['km']:.3f} km** over {s['fields']} fields, {s['rows']} rows "
             f"({s['sim_s'] / 3600:.2f} h simulated; {s['wall_s'] / 60:.1f} min wall on {s['workers']} workers, "
             f"real-time factor {s['real_time_factor']:.2f}, {s['sim_s'] / max(s['cpu_s'], 1e-9):.2f} per busy core"
             + (f", {s['wall_s'] / 60 / s['km']:.0f} min wall per km" if s["km"] > 0 else "")
             + f"; load average {s['load_before']} before, {s['load_after']} after)",
             f"- interventions: **{s['interventions']}** — " + ", ".join(f"{n} {kind}" for kind, n in
                                                                        s["by_kind"].items()),
             f"- km per intervention: **{_fmt(k['estimate'])}** (95 % interval {_fmt(k['low'])} … "
             f"{_fmt(k['high'])}, exact Poisson)",
             f"- cross-track error over {s['passes']} passes: RMS {_fmt(s['xte_rms_cm'])} cm, maximum "
             f"{_fmt(s['xte_max_cm'])} cm, per-pass RMS 95th percentile {_fmt(s['xte_rms_cm_per_pass_p95'])} cm; "
             f"heading error RMS {_fmt(s['heading_rms_deg'])}° (passes that reached their row end)",
             f"- camera {s['camera']['width']}x{s['camera']['height']} at {s['camera']['rate']:g} Hz; "
             f"seed {s['seed']}", "", "## Interventions", ""]
    items = [(f, i) for f in fields for i in f["interventions"]]
    if items:
        lines += ["| field | seed | kind | what | row | GIF |", "|---|---|---|---|---|---|"]
        lines += [f"| {f['index']} | {f['seed']} | {i['kind']} | {i['detail']} | {i['row']} | {i.get('gif', '')} |"
                  for f, i in items]
    else:
        lines.append("None.")
    lines += ["", "## Worst fields", "", "| field | seed | interventions | XTE max (cm) | conditions |",
              "|---|---|---|---|---|"]
    for wf in s["worst_fields"]:
        cond = ", ".join(f"{k} {v:.3g}" for k, v in wf["conditions"].items())
        lines.append(f"| {wf['index']} | {wf['seed']} | {wf['interventions']} | {_fmt(wf['xte_max_cm'], '.1f')} "
                     f"| {cond} |")
    return "\n".join(lines) + "\n"


def run_endurance(km: float, fields_file: str, out: Path, seed: int = 0, workers: int = 0,
                  camera: dict | None = None, cluster: str | None = None, max_fields: int = 100000,
                  command: str = "", log=sys.stderr) -> dict:
    """Drive fields until ``km`` are driven; writes endurance.md, endurance.json (and GIFs)."""
    from .pool import default_workers, run_tasks

    dist = load_distribution(fields_file)
    if km <= 0:
        raise ConfigError("--km must be > 0")
    camera = dict(camera or {})
    out.mkdir(parents=True, exist_ok=True)
    load_before = " ".join(f"{v:.1f}" for v in os.getloadavg())
    t0 = time.perf_counter()
    results: list[dict] = []
    driven = 0.0
    tasks = _tasks(dist, seed, out, camera)
    if cluster:
        from .cluster import run_tasks_on_cluster

        stream = run_tasks_on_cluster(cluster, drive_endurance_field, tasks, workers)
    else:
        stream = run_tasks(drive_endurance_field, tasks, workers)
    for res in stream:
        results.append(res)
        driven += res["km"]
        print(f"field {res['index']}: {res['km'] * 1000:.0f} m, {len(res['interventions'])} interventions "
              f"({driven:.3f} of {km:g} km)", file=log)
        if driven >= km or len(results) >= max_fields:
            break
    stream.close()
    wall = time.perf_counter() - t0
    for gif in (out / "interventions").glob("field*.gif"):  # fields in flight when the distance was reached
        if int(gif.name[5:9]) >= len(results):
            gif.unlink()
    summary = summarise(results, km)
    summary.update(distribution=dist.name, fields_file=str(fields_file), seed=seed, wall_s=wall,
                   workers=workers or default_workers(), cluster=cluster or "",
                   real_time_factor=summary["sim_s"] / wall, camera=_camera_of(results, camera),
                   load_before=load_before, load_after=" ".join(f"{v:.1f}" for v in os.getloadavg()))
    (out / "endurance.json").write_text(json.dumps({"summary": summary, "fields": results}, indent=1))
    (out / "endurance.md").write_text(markdown(summary, results, command or f"croprow experiment endurance "
                                                                            f"--km {km:g} --fields {fields_file}"))
    return summary


def _camera_of(results: list[dict], camera: dict) -> dict:
    cam = results[0]["overrides"]["camera"] if results else camera
    return {"width": cam["width"], "height": cam["height"], "rate": cam["rate"]}
