"""Three runs of the DDS graph and one of the fast loop on tests/test_fastloop.py's two fields: the
cross-track error per pass (graph_spread.md)."""
import json
import tempfile
from pathlib import Path

from croprow_bringup.fast_field import run_field_fast
from croprow_bringup.field_experiment import run_field

SETS = ["field.row_length=3.0", "field.row_count=5", "camera.rate=10", "camera.width=320", "camera.height=180"]


def passes(out: Path) -> list[tuple[float, float]]:
    trials = json.loads((out / "trials.json").read_text())
    return [(round(p["xte_rms_cm"], 2), round(p["xte_max_cm"], 2)) for m in trials for p in m["passes"]]


for k in range(3):
    out = Path(tempfile.mkdtemp())
    run_field(2, 2, out, "field", SETS, seed=1, gif_trial=None, progress=False)
    print("graph", k + 1, passes(out), flush=True)
out = Path(tempfile.mkdtemp())
run_field_fast(2, 2, out, "field", SETS, seed=1, workers=1)
print("fast loop", passes(out), flush=True)
