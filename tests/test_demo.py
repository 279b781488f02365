"""``make demo`` at toy sizes: every step runs, and the summary (printed, and as summary.json) reports
what the steps wrote.

The demo runs each step as ``python -m TOOL ...``; here each such call goes to ``TOOL.cli.main`` in
this process instead (``_in_process``), so the test pays for no interpreter or torch start-up per
step. Everything else is the demo's own code: its commands, their order, its summary. That
``python -m TOOL`` starts each tool is checked by ``tests/test_entry_points.py``."""

import importlib
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

DEMO = Path(__file__).resolve().parents[1] / "examples" / "demo.py"


def _load_demo():
    spec = importlib.util.spec_from_file_location("synthloc_demo", DEMO)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _in_process(command, *args, **kwargs):
    """``subprocess.run([python, "-m", tool, *argv])`` as the demo calls it, run in this process."""
    python, flag, tool, *argv = command
    assert (python, flag) == (sys.executable, "-m") and tool in ("synthgen", "detect", "stereo"), command
    code = importlib.import_module(f"{tool}.cli").main(argv)
    return subprocess.CompletedProcess(command, code)


@pytest.mark.slow
def test_demo_runs_every_step_and_summarises_its_own_outputs(tmp_path, capsys, monkeypatch):
    demo = _load_demo()
    monkeypatch.setattr(demo.subprocess, "run", _in_process)
    out = tmp_path / "demo"
    assert demo.main(["--out", str(out), "--num-images", "12", "--num-pairs", "2", "--epochs", "1",
                      "--size", "160x100"]) == 0
    stdout = capsys.readouterr().out
    summary = stdout[stdout.index("== demo summary"):]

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
    # Both datasets come from the demo's own camera config, which is in the COCO info, at --size
    # (the stereo pairs twice as large).
    info = json.loads((out / "test" / "annotations.json").read_text())["info"]
    assert info["config"]["placement"]["mode"] == "camera"
    assert info["config"]["camera"]["hfov_deg"] == 60.0
    sizes = {(im["width"], im["height"]) for split in ("train", "test")
             for im in json.loads((out / split / "annotations.json").read_text())["images"]}
    assert sizes == {(160, 100), (320, 200)}
