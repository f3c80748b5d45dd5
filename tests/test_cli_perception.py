"""``croprow detect`` / ``eval`` as a user runs them, on fixture images and broken files."""
import json
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]


def run(*args, timeout=300):
    return subprocess.run(CROPROW + [str(a) for a in args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def image_dir(tmp_path_factory, fixtures):
    d = tmp_path_factory.mktemp("images")
    for p in (fixtures / "field" / "image").glob("*.jpg"):
        shutil.copy(p, d / p.name)
    (d / "empty.jpg").write_bytes(b"")
    (d / "notes.png").write_text("this is not an image")
    cv2.imwrite(str(d / "sliver.png"), np.zeros((4, 300, 3), np.uint8))
    return d


def test_detect_writes_one_record_per_image_and_survives_bad_files(image_dir, tmp_path):
    out = tmp_path / "results.jsonl"
    res = run("detect", image_dir, "--out-file", out, "--overlays", tmp_path / "ov")
    assert res.returncode == 0, res.stderr
    recs = {r["image"].split("/")[-1]: r for r in map(json.loads, out.read_text().splitlines())}
    assert len(recs) == 8
    for name in ("0.jpg", "17.jpg", "60.jpg", "120.jpg", "201.jpg"):
        r = recs[name]
        assert {"lx1", "lx2", "theta_deg", "confidence", "anchor_fallback", "latency_ms"} <= set(r)
        assert "error" not in r and r["lx2"] is not None and 0 <= r["lx2"] < r["width"]
        assert (tmp_path / "ov" / name.replace(".jpg", ".png")).is_file()
    assert "empty file" in recs["empty.jpg"]["error"] and recs["empty.jpg"]["lx1"] is None
    assert "not a decodable image" in recs["notes.png"]["error"]
    assert "too small" in recs["sliver.png"]["error"]
    assert "3 unreadable" in res.stderr


# median |ΔLx2| (px @512) on the five fixture frames: bounds with room above what each shipped network scores
@pytest.mark.parametrize("model,bound", [([], 12), (["--model", "croprow_unet.pt"], 20),
                                         (["--model", "croprow_unet_192_strided.pt"], 18)],
                         ids=["default-192", "shipped-256", "shipped-192-strided"])
@pytest.mark.slow
def test_detect_finds_the_central_row_of_field_images(fixtures, tmp_path, model, bound):
    from croprow_perception.evaluation.groundtruth import central_row_from_label
    from croprow_perception.segmentation.dataset import read_label

    out = tmp_path / "r.jsonl"
    # a bare file name not in the working folder names a shipped model
    assert run("detect", fixtures / "field" / "image", "--out-file", out, *model).returncode == 0
    errs = []
    for r in map(json.loads, out.read_text().splitlines()):
        stem = r["image"].split("/")[-1].split(".")[0]
        truth = central_row_from_label(read_label(fixtures / "field" / "label" / f"{stem}.png")).scaled(
            r["width"], r["height"])
        errs.append(abs(r["lx2"] - truth.lx2) * 512 / r["width"])
    assert np.median(errs) < bound, errs


@pytest.mark.slow
def test_missing_or_corrupt_model_fails_with_a_clear_message(fixtures, tmp_path):
    res = run("detect", fixtures / "field" / "image", "--model", tmp_path / "none.pt")
    assert res.returncode != 0 and "model file not found" in res.stderr and "Traceback" not in res.stderr
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 64)
    res = run("detect", fixtures / "field" / "image", "--model", bad)
    assert res.returncode != 0 and "not a readable torch checkpoint" in res.stderr
    bad.write_text("not a checkpoint\n")  # torch's own message for this runs to a dozen lines
    res = run("detect", fixtures / "field" / "image", "--model", bad)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("croprow:")]
    assert res.returncode != 0 and len(lines) == 1 and "not a readable torch checkpoint" in lines[0]
    assert res.stderr.strip().splitlines()[-1] == lines[0], res.stderr


@pytest.mark.slow
def test_eval_runs_detection_and_writes_reports(fixtures, tmp_path):
    res = run("eval", "--data", fixtures / "field", "--out", tmp_path / "ev", "--overlays")
    assert res.returncode == 0, res.stderr
    report = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert report["overall"]["images"] == 5 and report["overall"]["detection_rate"] == 1.0
    assert "all" in report["categories"] and any(k.startswith("auto:") for k in report["categories"])
    # the report names what made it: the shipped default, run as the node runs it by default
    mirrored = report["detector"].pop("mirrored_frames")
    assert report["detector"] == {"model": "croprow_unet_256x112.pt", "input_size": "256x112", "flip_average": False,
                                  "flip_below": 0.0, "colour_floor": 0.0156, "blue_floor": 0.885}
    records = [json.loads(line) for line in (tmp_path / "ev" / "per_image.jsonl").read_text().splitlines()]
    assert mirrored == sum(r["mirrored"] for r in records)  # each image says whether the mirror pass ran
    md = (tmp_path / "ev" / "eval.md").read_text()
    assert "| all | 5 |" in md and ("Detector: croprow_unet_256x112.pt (256x112 input), network.flip_average off, "
                                    "network.flip_below 0") in md
    assert (tmp_path / "ev" / "eval.png").stat().st_size > 5000
    assert len(list((tmp_path / "ev" / "overlays").glob("*.png"))) == 5


def test_eval_of_given_predictions_with_categories(fixtures, tmp_path):
    from croprow_perception.evaluation.groundtruth import central_row_from_label
    from croprow_perception.segmentation.dataset import read_label

    preds = tmp_path / "p.jsonl"
    lines = []
    for lab in sorted((fixtures / "field" / "label").glob("*.png")):
        t = central_row_from_label(read_label(lab)).scaled(320, 320)
        shift = 5.0 if lab.stem == "0" else 0.0  # 5 px at 320 wide = 8 px at 512
        rec = {"image": f"x/{lab.stem}.jpg", "width": 320, "height": 320, "lx1": t.lx1, "lx2": t.lx2 + shift}
        lines.append(rec if lab.stem != "201" else {"image": "x/201.jpg", "lx1": None, "lx2": None})  # one miss
    preds.write_text("\n".join(map(json.dumps, lines)) + "\n")
    cats = tmp_path / "cats.csv"
    cats.write_text("name,category\n0,c\n17,c,g\n60,d\n")
    res = run("eval", "--data", fixtures / "field", "--pred", preds, "--categories", cats, "--out", tmp_path / "e")
    assert res.returncode == 0, res.stderr
    rep = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert rep["detector"] is None and "Detector:" not in (tmp_path / "e" / "eval.md").read_text()  # none ran
    assert rep["overall"]["detection_rate"] == pytest.approx(0.8)
    assert rep["overall"]["dlx2_mean_px"] == pytest.approx(8.0 / 4, abs=0.01)
    assert rep["categories"]["small crops"]["images"] == 2 and rep["categories"]["sunny"]["images"] == 1
    assert rep["categories"]["uncategorised"]["images"] == 2
    lo, hi = rep["overall"]["dlx2_interval_px"]
    assert lo == pytest.approx(0.0, abs=1e-9) and 0 < hi <= 8.0  # one image of four off by 8 px


@pytest.mark.slow
def test_eval_against_a_baseline_reports_the_paired_difference(fixtures, tmp_path):
    """The same predictions against themselves differ by nothing; a second set with one line 8 px off at
    512 differs by 8 px on that image (2 px over four) and its interval holds that."""
    from croprow_perception.evaluation.groundtruth import central_row_from_label
    from croprow_perception.segmentation.dataset import read_label

    runs = {}
    for name, shift in (("exact", 0.0), ("shifted", 5.0)):
        preds = tmp_path / f"{name}.jsonl"
        recs = []
        for lab in sorted((fixtures / "field" / "label").glob("*.png"))[:4]:
            t = central_row_from_label(read_label(lab)).scaled(320, 320)
            off = shift if lab.stem == "0" else 0.0
            recs.append({"image": f"x/{lab.stem}.jpg", "width": 320, "height": 320, "lx1": t.lx1, "lx2": t.lx2 + off})
        preds.write_text("\n".join(map(json.dumps, recs)) + "\n")
        runs[name] = preds
    data = tmp_path / "four"
    for sub in ("image", "label"):
        (data / sub).mkdir(parents=True)
        for f in sorted((fixtures / "field" / sub).iterdir())[:4]:
            (data / sub / f.name).write_bytes(f.read_bytes())
    assert run("eval", "--data", data, "--pred", runs["exact"], "--out", tmp_path / "a").returncode == 0
    res = run("eval", "--data", data, "--pred", runs["shifted"], "--out", tmp_path / "b",
              "--baseline", tmp_path / "a")
    assert res.returncode == 0, res.stderr
    diff = json.loads((tmp_path / "b" / "eval.json").read_text())["baseline"]
    assert diff["images"] == 4 and diff["dlx2_diff_px"] == pytest.approx(2.0, abs=0.01)
    lo, hi = diff["dlx2_diff_interval_px"]
    # three of four draws are 0 px: a mean of 8 px (all four the shifted image) has p = 1/256, one of 6 px or
    # more p = 13/256, so the upper end is 6 px
    assert lo == pytest.approx(0.0, abs=1e-9) and hi == pytest.approx(6.0)
    assert "Against" in (tmp_path / "b" / "eval.md").read_text()
    same = run("eval", "--data", data, "--pred", runs["exact"], "--out", tmp_path / "c",
               "--baseline", tmp_path / "a" / "per_image.jsonl")
    d = json.loads((tmp_path / "c" / "eval.json").read_text())["baseline"]
    assert same.returncode == 0 and d["dtheta_diff_deg"] == 0.0 and (d["dtheta_better"], d["dtheta_worse"]) == (0, 0)
    # the intervals' resampling is in the report: chosen (four images: single ones) or given
    assert json.loads((tmp_path / "a" / "eval.json").read_text())["bootstrap"]["block"] == 1
    blocks = run("eval", "--data", data, "--pred", runs["exact"], "--out", tmp_path / "d", "--block", "2")
    rep = json.loads((tmp_path / "d" / "eval.json").read_text())
    assert blocks.returncode == 0 and rep["bootstrap"]["block"] == 2 and not rep["bootstrap"]["block_chosen"]
    assert "runs of 2 consecutive images (--block)" in (tmp_path / "d" / "eval.md").read_text()


def test_eval_of_predictions_that_found_nothing_is_a_report_not_a_crash(fixtures, tmp_path):
    preds = tmp_path / "none.jsonl"
    names = sorted(p.name for p in (fixtures / "field" / "image").iterdir())
    preds.write_text("".join(json.dumps({"image": n, "found": False, "lx1": None, "lx2": None}) + "\n"
                             for n in names))
    res = run("eval", "--data", fixtures / "field", "--pred", preds, "--out", tmp_path / "e")
    assert res.returncode == 0, res.stderr
    rep = json.loads((tmp_path / "e" / "eval.json").read_text())
    assert rep["overall"]["images"] == len(names) and rep["overall"]["detected"] == 0
    assert f"No row detected in any of the {len(names)} images" in (tmp_path / "e" / "eval.md").read_text()


def test_robustness_pairs_each_condition_with_the_clean_frames(fixtures, tmp_path):
    """exposure:1 is the frame itself: it must differ from clean by exactly nothing; a grey frame is a
    condition like any other, reported whether or not a row is found in it."""
    res = run("robustness", "--data", fixtures / "field", "--corruption", "exposure:1", "--corruption",
              "saturation:0", "--out", tmp_path / "r", "--threads", "1", "--network-flip-average", "true")
    assert res.returncode == 0, res.stderr
    rep = json.loads((tmp_path / "r" / "robustness.json").read_text())
    assert rep["detector"]["flip_average"] is True  # the flag reached the detector, and the report says so
    assert list(rep["conditions"]) == ["clean", "exposure:1", "saturation:0"]
    clean, same = rep["conditions"]["clean"], rep["conditions"]["exposure:1"]
    assert clean["images"] == same["images"] == len(list((fixtures / "field" / "image").iterdir()))
    assert same["dtheta_mean_deg"] == clean["dtheta_mean_deg"]
    d = same["against_clean"]
    assert d["images"] == clean["detected"] and d["dtheta_diff_deg"] == 0.0 and d["dtheta_diff_interval_deg"] == [0, 0]
    assert "saturation:0" in (tmp_path / "r" / "robustness.md").read_text()
    assert all((tmp_path / "r" / f).stat().st_size > 1000 for f in ("robustness.png", "examples.jpg"))


@pytest.mark.slow
def test_bench_perception_compares_models_interleaved():
    res = run("bench", "perception", "--frames", "3", "--model", "croprow_unet.pt", "--model",
              "croprow_unet_192.pt", "--json")
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    first, second = rep["models"]
    assert (first["model"], first["input_size"], second["model"], second["input_size"]) == (
        "croprow_unet.pt", "256x256", "croprow_unet_192.pt", "192x192")
    assert first["ratio"] == first["ratio_1thread"] == 1.0 and second["ratio"] > 0
    for m in rep["models"]:
        for stage in ("end_to_end", "decode", "prepare", "unet", "after_unet", "tsm", "line_curve"):
            assert 0 < m[f"{stage}_ms_median"] <= m[f"{stage}_ms_p90"] < 10_000
        assert m["stage_ms"] == max(m["decode_ms_median"] + m["prepare_ms_median"],
                                    m["unet_ms_median"] + m["after_unet_ms_median"])
    assert rep["decoded"] == "640x360"  # the JPEG is decoded at half scale for both inputs
    assert 0 < rep["cpu"]["bench_cores"] <= rep["cpu"]["cores"]  # and it says what the machine gave it
    assert rep["cpu"]["busy"] + rep["cpu"]["idle"] + rep["cpu"]["steal"] == pytest.approx(1.0)


@pytest.mark.slow
def test_bench_perception_times_a_stream_of_real_frames(fixtures):
    """``--stream``: the path over real frames as the camera sends them (1280x720 JPEG), unsure ones among
    them — the median, p90 and mean a robot sees, and how many frames took the mirror pass (none by default:
    network.flip_below 0)."""
    res = run("bench", "perception", "--frames", "2", "--stream", fixtures / "field", "--json")
    assert res.returncode == 0, res.stderr
    (m,) = json.loads(res.stdout)["models"]
    assert m["stream_frames"] == 5 and m["stream_mirrored"] == 0 and m["stream_mirrored_share"] == 0.0
    for suffix in ("", "_1thread"):
        assert 0 < m[f"stream_ms_median{suffix}"] <= m[f"stream_ms_p90{suffix}"] < 10_000
        assert 0 < m[f"stream_ms_mean{suffix}"] < 10_000
        assert 0 < m[f"unsure_frame_ms_median{suffix}"] <= m[f"unsure_frame_ms_p90{suffix}"] < 10_000
