"""benchmarks/run_all.py: RESULT lines in, results.json kept, RESULTS.md and the docs rendered from it,
and no figure in README.md or docs/ that results.json does not hold."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name):
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


run_all = load("run_all")

# Real rows of benchmarks/results.json, among them the one whose name holds "|" (an old markdown
# reader split it into cells and dropped it).
PIPE = "SGBM check: median over objects of |median SGBM disparity - ground truth| (goal < 1)"
STDOUT = "\n".join([
    "human text the benchmark prints",
    "stereo 1982x1218 fast whole pair: 157 ms",
    "RESULT\tstereo 1982x1218 fast whole pair\t157\tms\tstereo_1982x1218_fast_whole_pair",
    f"RESULT\t{PIPE}\t0.150\tpx\tsgbm_median",
    "RESULT\tIoU annotation vs visible mask, min\t1.000000\t",  # an older 3-field line: key derived
    "RESULT\tstereo 1982x1218 accurate whole pair / bare SGBM_3WAY (goal <= 2.5)\t1.51\tx",
])


def fake_results(stdout=STDOUT):
    data = {"benchmarks": {}}
    run_all.record(data, "bench_x", run_all.Run(run_all.parse_results(stdout), 12.0, True),
                   "AMD EPYC, 2 cores, no GPU", "2026-12-13")
    return data


def test_result_prints_a_line_run_all_parses(capsys):
    common = load("_common")
    common.result(PIPE, 0.15, "px", fmt=".3f")
    common.result("stereo 1982x1218 bare SGBM_3WAY (numDisparities 128)", 2345.6, "ms", key="bare_ms")
    common.result("IoU, mean", 1.0, "", fmt=".6f")
    out = capsys.readouterr().out
    assert f"{PIPE}: 0.150 px" in out  # the human line
    figures = run_all.parse_results(out)
    assert [(f["key"], f["name"], f["text"], f["value"], f["unit"]) for f in figures] == [
        ("sgbm_check_median_over_objects_of_median_sgbm_disparity_ground_truth_goal_1", PIPE, "0.150", 0.15, "px"),
        ("bare_ms", "stereo 1982x1218 bare SGBM_3WAY (numDisparities 128)", "2346", 2346, "ms"),  # no exponent
        ("iou_mean", "IoU, mean", "1.000000", 1.0, "")]
    with pytest.raises(ValueError, match="tab or a newline"):
        common.result("a\tb", 1.0)
    with pytest.raises(ValueError, match="key 'Bad Key'"):
        common.result("x", 1.0, key="Bad Key")


def test_results_json_round_trips_real_rows_and_the_table_keeps_the_pipe_row(tmp_path):
    data = fake_results()
    path = tmp_path / "results.json"
    run_all.save_results(data, path)
    back = run_all.load_results(path)
    assert back["benchmarks"] == data["benchmarks"]
    figures = back["benchmarks"]["bench_x"]["figures"]
    assert [f["key"] for f in figures] == [
        "stereo_1982x1218_fast_whole_pair", "sgbm_median", "iou_annotation_vs_visible_mask_min",
        "stereo_1982x1218_accurate_whole_pair_bare_sgbm_3way_goal_2_5"]
    assert figures[2]["text"] == "1.000000" and figures[2]["value"] == 1.0
    lines = path.read_text().splitlines()
    assert sum('"key": ' in line for line in lines) == 4  # one figure per line: merges stay local

    table = run_all.results_md(back)
    rows = [run_all.split_row(line) for line in table.splitlines() if line.startswith("| ")]
    assert rows[0] == ["figure", "value", "unit"]
    assert [PIPE, "0.150", "px"] in rows  # one row, three cells, the pipes kept
    assert all(len(row) == 3 for row in rows)
    assert "`bench_x`: measured 2026-12-13 on AMD EPYC, 2 cores, no GPU" in table


def test_an_only_run_replaces_its_benchmark_and_keeps_the_others():
    data = fake_results()
    data["benchmarks"]["bench_y"] = json.loads(json.dumps(data["benchmarks"]["bench_x"]))
    fresh = run_all.parse_results("RESULT\tstereo 1982x1218 fast whole pair\t160\tms\n")
    run_all.record(data, "bench_x", run_all.Run(fresh, 3.0, True), "box", "2026-12-14")
    assert [f["text"] for f in data["benchmarks"]["bench_x"]["figures"]] == ["160"]
    assert len(data["benchmarks"]["bench_y"]["figures"]) == 4  # untouched, the "|" row included
    # A failed run keeps the figures it had and says so.
    run_all.record(data, "bench_y", run_all.Run([], 1.0, False), "box", "2026-12-14")
    assert len(data["benchmarks"]["bench_y"]["figures"]) == 4
    assert data["benchmarks"]["bench_y"]["status"] == "failed"
    assert run_all.duplicate_keys(fresh + fresh) == ["stereo_1982x1218_fast_whole_pair"]


def test_spans_render_from_the_results_and_name_what_is_missing():
    data = fake_results()
    doc = ("Fast takes <!-- fig: bench_x/stereo_1982x1218_fast_whole_pair -->old<!-- /fig --> and accurate "
           "<!-- fig: bench_x/stereo_1982x1218_accurate_whole_pair_bare_sgbm_3way_goal_2_5 --><!-- /fig --> of it.\n"
           "<!-- results: bench_x/sgbm_median -->\nstale\n<!-- /results -->\n"
           "```\n<!-- fig: bench_x/nothing -->an example of the syntax<!-- /fig -->\n```\n")
    out = run_all.render_text(doc, data, "doc.md")
    assert "Fast takes <!-- fig: bench_x/stereo_1982x1218_fast_whole_pair -->157 ms<!-- /fig -->" in out
    assert "-->1.51×<!-- /fig --> of it." in out
    assert "| SGBM check: median over objects of \\|median SGBM disparity - ground truth\\| (goal < 1) | 0.150 px | " \
           "`bench_x` |" in out
    assert "stale" not in out and "an example of the syntax" in out  # code blocks are left alone
    assert run_all.render_text(out, data, "doc.md") == out
    with pytest.raises(run_all.DocError, match=r"doc.md:2: figure 'bench_x/sgbm_mediam' is not in results.json "
                                               r"\(did you mean bench_x/sgbm_median\?\)"):
        run_all.render_text("x\n<!-- fig: bench_x/sgbm_mediam -->0.150 px<!-- /fig -->", data, "doc.md")
    with pytest.raises(run_all.DocError, match="benchmark 'bench_z' is not in results.json"):
        run_all.render_text("<!-- results: bench_z -->\n<!-- /results -->", data, "doc.md")


@pytest.mark.parametrize("text, flagged", [
    ("a bare call took 0.84–1.02 s, fast 0.23–0.24 s", ["0.84–1.02 s", "0.23–0.24 s"]),
    ("the whole pair is 0.23–0.26× the bare call, accurate 1.11–1.33×", ["0.23–0.26×", "1.11–1.33×"]),
    ("one worker 24.0 images/s, two workers 29.4 images/s, 1.22x", ["24.0 images/s", "29.4 images/s", "1.22x"]),
    ("the median is 0.08 % (mean 0.27 %), about 1.8 % against axis depths", ["0.08 %", "0.27 %", "1.8 %"]),
    ("median error 0.150 px; depth 0.006 m; bbox AP 0.050  AP50 0.242", ["0.150 px", "0.006 m", "AP 0.050",
                                                                         "AP50 0.242"]),
    ("peak memory 150 MiB; a run of 7 min", ["150 MiB", "7 min"]),
    # Settings, thresholds and goals are not measured figures.
    ("erode by 15 % of the width, --min-area 400 px, depths of 2 to 20 m, the 16 MiB bound is at most 16 MiB",
     ["16 MiB"]),
    ("aim for under 0.5 px; goal <= 2.5x; f = 991 px and B = 0.12 m; resnet50 v2.0 x", []),
    ("`0.84 s` in code, <!-- fig: b/k -->0.36×<!-- /fig --> generated\n```\n1.51x\n```\n", []),
])
def test_stray_figures_flags_measured_shapes_only(text, flagged):
    assert [found for _, _, found in run_all.stray_figures(text)] == sorted(flagged, key=text.index)


def test_docs_quote_only_figures_of_the_results_file():
    """The README and docs/ agree with benchmarks/results.json, and type in no measured figure."""
    data = run_all.load_results(ROOT / "benchmarks" / "results.json")
    docs = run_all.doc_paths(ROOT)
    assert {p.name for p in docs} >= {"README.md", "synthgen.md", "detect.md", "stereo.md", "formats.md",
                                      "benchmarks.md"}
    assert run_all.check_docs(data, docs) == []
    assert run_all.results_md(data) == (ROOT / "benchmarks" / "RESULTS.md").read_text(encoding="utf-8")
    for bench in data["benchmarks"]:
        assert (ROOT / "benchmarks" / f"{bench}.py").is_file(), f"results.json holds {bench}, which has no script"


def test_check_command_agrees_and_writes_nothing():
    before = {p: p.read_bytes() for p in [*run_all.doc_paths(ROOT), ROOT / "benchmarks" / "RESULTS.md"]}
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run_all.py"), "--check"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert {p: p.read_bytes() for p in before} == before


def test_readme_is_a_short_guide():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines; reference material belongs in docs/"


def test_bench_detect_keep_never_replaces_what_it_did_not_write(tmp_path):
    """Issue 20 item 26: --keep DIR is an output folder: one holding files is refused (and with
    --overwrite only an earlier bench_detect's files would go), before any measurement."""
    bench_detect = load("bench_detect")
    keep = tmp_path / "keep"
    (keep / "overhead_run_0").mkdir(parents=True)
    (keep / "overhead_run_0" / "best.pt").write_bytes(b"someone's run")
    (keep / "synthgen_1.yaml").write_text("mine: 1\n")
    before = {p: p.read_bytes() for p in keep.rglob("*") if p.is_file()}
    with pytest.raises(SystemExit, match=rf"bench_detect: --keep {keep} already holds files: pass --overwrite"):
        bench_detect.main(["--keep", str(keep)])
    with pytest.raises(SystemExit, match=r"holds overhead_run_0/best.pt, synthgen_1.yaml but is no "
                                         r"benchmarks/bench_detect.py output"):
        bench_detect.main(["--keep", str(keep), "--overwrite"])
    assert {p: p.read_bytes() for p in keep.rglob("*") if p.is_file()} == before
