"""benchmarks/run_all.py: RESULT lines in, one table out (RESULTS.md and the README's copy)."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_run_all():
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_benchmark_prints_result_lines():
    for script in sorted((ROOT / "benchmarks").glob("bench_*.py")):
        assert "result(" in script.read_text(encoding="utf-8"), f"{script.name} prints no RESULT line"


def test_result_lines_become_a_table_and_the_readme_block(tmp_path, monkeypatch):
    run_all = load_run_all()
    rows = run_all.parse_results("noise\nRESULT\tpairs/s at 960x600\t4.2\tpairs/s\nRESULT\tbare\t7\n")
    assert rows == [("pairs/s at 960x600", "4.2", "pairs/s"), ("bare", "7", "")]

    # A run of no benchmark keeps the rows of an earlier table, machine included.
    out = tmp_path / "RESULTS.md"
    out.write_text("| figure | value | unit | machine | benchmark |\n|---|---|---|---|---|\n"
                   "| speed | 4.2 | img/s | box, 2 cores, no GPU | `bench_x` |\n", encoding="utf-8")
    assert run_all.main(["--only", "no_such_bench", "--out", str(out)]) == 0
    assert run_all.read_table(out) == [("speed", "4.2", "img/s", "bench_x", "box, 2 cores, no GPU")]

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{run_all.BEGIN}\nold\n{run_all.END}\nrest\n", encoding="utf-8")
    monkeypatch.setattr(run_all, "README", readme)
    assert run_all.update_readme("| new |")
    assert readme.read_text(encoding="utf-8") == f"intro\n{run_all.BEGIN}\n| new |\n{run_all.END}\nrest\n"
    readme.write_text("no markers\n", encoding="utf-8")
    assert not run_all.update_readme("| new |")
    assert readme.read_text(encoding="utf-8") == "no markers\n"
