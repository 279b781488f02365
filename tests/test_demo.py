"""``make demo`` at toy sizes: every step runs, and the summary (printed, and as summary.json) reports
what the steps wrote."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

DEMO = Path(__file__).resolve().parents[1] / "examples" / "demo.py"


@pytest.mark.slow
def test_demo_runs_every_step_and_summarises_its_own_outputs(tmp_path):
    out = tmp_path / "demo"
    done = subprocess.run([sys.executable, str(DEMO), "--out", str(out), "--num-images", "24",
                           "--num-pairs", "2", "--epochs", "1"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = done.stdout[done.stdout.index("== demo summary"):]

    for path in ("train/preview.png", "train/annotations_val.json", "test/calib.yaml", "run/best.pt",
                 "run/val_metrics.json", "results.json", "localization.json", "synthgen_demo.yaml", "summary.json"):
        assert (out / path).is_file(), path
    overlays = sorted(p.name for p in (out / "overlays").iterdir() if not p.name.startswith("."))  # less the record
    assert overlays == ["000000.png", "000001.png"]

    ap = json.loads((out / "run" / "val_metrics.json").read_text())
    loc = json.loads((out / "localization.json").read_text())
    assert f"segm AP {ap['segm']['AP']:.3f}  AP50 {ap['segm']['AP50']:.3f}" in summary
    assert f"bbox AP {ap['bbox']['AP']:.3f}" in summary
    assert f"matched objects     {loc['matched']} of {loc['matched'] + loc['missed']} in 2 stereo pairs" in summary
    # The summary as data: what benchmarks/bench_demo.py records for the README.
    figures = json.loads((out / "summary.json").read_text())
    assert figures["segm"] == {"AP": ap["segm"]["AP"], "AP50": ap["segm"]["AP50"]}
    assert figures["bbox"]["AP50"] == ap["bbox"]["AP50"]
    assert (figures["matched"], figures["objects"]) == (loc["matched"], loc["matched"] + loc["missed"])
    assert figures["median_rel_depth_error"] == loc["median_rel_depth_error"]
    assert (figures["num_pairs"], figures["epochs"]) == (2, 1) and figures["training_seconds"] > 0
    assert figures["outputs"]["model"] == str(out / "run" / "best.pt")
    # Both datasets come from the demo's own camera config, which is in the COCO info.
    info = json.loads((out / "test" / "annotations.json").read_text())["info"]
    assert info["config"]["placement"]["mode"] == "camera"
    assert info["config"]["camera"]["hfov_deg"] == 60.0
