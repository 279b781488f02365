"""Run every ``benchmarks/bench_*.py``, keep their figures as data, and render the docs from it.

Each benchmark prints what it measures for a human, plus one machine-readable line per figure
(``_common.result``):

    RESULT<TAB>figure name<TAB>value<TAB>unit<TAB>key

This script keeps those figures in ``benchmarks/results.json`` (per benchmark: date, machine,
Python version, run time, and its figures with a stable key, name, value and unit), and renders
from that file alone:

- ``benchmarks/RESULTS.md``: every figure, one table per benchmark;
- the generated spans of ``README.md`` and ``docs/*.md``:
  ``<!-- results: bench_x bench_y/key ... -->...<!-- /results -->`` a table of a benchmark's
  figures or of chosen ones (``*``: all), and ``<!-- fig: bench_x/key -->...<!-- /fig -->`` one
  value with its unit inside a sentence.

A run with ``--only`` replaces the figures of the benchmarks it runs and keeps the others'; a
full run also drops benchmarks whose script is gone; a benchmark that fails keeps its previous
figures (and the run exits 1). ``tests/test_benchmarks.py`` fails when a doc quotes a figure that
results.json lacks, shows a value that differs from it, or types in a figure outside the
generated spans (``stray_figures`` says which shapes count).

Usage: ``make bench`` or ``python benchmarks/run_all.py [--only NAME ...]``;
``--render-only`` re-renders RESULTS.md and the docs from results.json without running anything;
``--check`` only reports docs that are out of date or quote figures by hand.
"""

from __future__ import annotations

import argparse
import datetime
import difflib
import json
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from _common import figure_key  # noqa: E402

from synthloc.fileio import atomic_path  # noqa: E402

RESULTS_JSON = HERE / "results.json"
RESULTS_MD = HERE / "RESULTS.md"
ABOUT = ("Written by make bench (benchmarks/run_all.py); benchmarks/RESULTS.md and the generated spans of "
         "README.md and docs/ are rendered from it. Do not edit by hand.")


def doc_paths(root: Path = ROOT) -> list[Path]:
    """The markdown files whose generated spans are rendered: README.md and docs/*.md."""
    return [p for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))] if p.is_file()]


def machine() -> str:
    """One line describing where the figures were measured."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = "no GPU"
    try:
        import torch

        if torch.cuda.is_available():
            gpu = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {gpu}"


# ------------------------------------------------------------------------------ figures as data
def number(text: str) -> int | float | str:
    """The numeric value of a printed figure, or the text itself when it is not a number."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return text
    return value if value == value and abs(value) != float("inf") else text


def figure(name: str, text: str, unit: str = "", key: str | None = None) -> dict:
    """One figure as results.json keeps it."""
    return {"key": key or figure_key(name), "name": name, "value": number(text), "text": text, "unit": unit}


def parse_results(stdout: str) -> list[dict]:
    """The figures of a benchmark's RESULT lines, in order (lines without a key get the default)."""
    figures = []
    for line in stdout.splitlines():
        if line.startswith("RESULT\t"):
            parts = line.split("\t")[1:] + ["", "", "", ""]
            figures.append(figure(parts[0], parts[1], parts[2], parts[3] or None))
    return figures


def duplicate_keys(figures: list[dict]) -> list[str]:
    seen, twice = set(), []
    for fig in figures:
        if fig["key"] in seen:
            twice.append(fig["key"])
        seen.add(fig["key"])
    return twice


def load_results(path: Path = RESULTS_JSON) -> dict:
    """results.json as a dict ``{"benchmarks": {name: {..., "figures": [...]}}}`` (empty if absent)."""
    if not path.is_file():
        return {"benchmarks": {}}
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("benchmarks"), dict):
        raise ValueError(f"{path}: not a results file (expected an object with 'benchmarks')")
    return data


def save_results(data: dict, path: Path = RESULTS_JSON) -> None:
    """Write results.json with one figure per line (benchmarks sorted), so that two engineers'
    ``--only`` runs of different benchmarks merge without conflicts."""
    dump = lambda value: json.dumps(value, ensure_ascii=False)  # noqa: E731
    lines = ["{", f' "about": {dump(ABOUT)},', ' "benchmarks": {']
    names = sorted(data["benchmarks"])
    for i, bench in enumerate(names):
        entry = data["benchmarks"][bench]
        lines.append(f"  {dump(bench)}: {{")
        lines += [f"   {dump(k)}: {dump(v)}," for k, v in entry.items() if k != "figures"]
        figures = [f"    {dump(fig)}" for fig in entry["figures"]]
        lines += ['   "figures": [', ",\n".join(figures), "   ]", "  }" + ("," if i < len(names) - 1 else "")]
    lines += [" }", "}", ""]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(line for line in lines if line), encoding="utf-8")


def lookup(data: dict) -> dict[str, dict]:
    """``{"bench_x/key": figure}`` over every benchmark."""
    return {f"{bench}/{fig['key']}": fig for bench, entry in data["benchmarks"].items() for fig in entry["figures"]}


# ------------------------------------------------------------------------------------ rendering
def shown(fig: dict) -> str:
    """A figure's value with its unit, as a sentence shows it: ``434 ms``, ``0.36×``, ``6.27 %``."""
    unit = fig["unit"]
    if not unit:
        return fig["text"]
    return f"{fig['text']}×" if unit == "x" else f"{fig['text']} {unit}"


def cell(text: str) -> str:
    """Text for a markdown table cell: ``|`` escaped, so a name such as ``|a - b|`` stays one cell."""
    return text.replace("|", "\\|")


def split_row(line: str) -> list[str]:
    """The cells of a markdown table row written with ``cell`` (an escaped ``\\|`` separates nothing)."""
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]


def benchmark_table(entry: dict) -> str:
    rows = [f"| {cell(f['name'])} | {cell(f['text'])} | {cell(f['unit'])} |" for f in entry["figures"]]
    return "\n".join(["| figure | value | unit |", "|---|---|---|", *rows])


def measured_line(bench: str, entry: dict) -> str:
    note = f"; {entry['note']}" if entry.get("note") else ""
    return (f"`{bench}`: measured {entry['date']} on {entry['machine']} with Python {entry['python']}"
            f" ({_seconds(entry)}{', FAILED' if entry.get('status') == 'failed' else ''}{note}).")


def _seconds(entry: dict) -> str:
    return "run time not recorded" if entry.get("seconds") is None else f"{entry['seconds']:.0f} s"


def full_tables(data: dict) -> str:
    """Every benchmark's figures: a line saying where and when, then its table."""
    parts = []
    for bench in sorted(data["benchmarks"]):
        entry = data["benchmarks"][bench]
        parts += [measured_line(bench, entry), "", benchmark_table(entry), ""]
    return "\n".join(parts).rstrip()


def results_md(data: dict) -> str:
    return "\n".join([
        "# Benchmark results",
        "",
        "Rendered from `benchmarks/results.json` by `make bench` (`python benchmarks/run_all.py`);",
        "each figure comes from the named script, which prints how it measured it. Do not edit by hand.",
        "",
        full_tables(data),
        "",
    ])


class DocError(ValueError):
    """A generated span that quotes a figure results.json does not have."""


def resolve(selector: str, data: dict, where: str) -> list[tuple[str, dict]]:
    """``bench_x`` (all its figures), ``bench_x/key`` or ``*`` -> [(benchmark, figure)]."""
    benches = data["benchmarks"]
    if selector == "*":
        return [(b, f) for b in sorted(benches) for f in benches[b]["figures"]]
    bench, _, key = selector.partition("/")
    if bench not in benches:
        hint = difflib.get_close_matches(bench, benches, n=1)
        raise DocError(f"{where}: benchmark {bench!r} is not in results.json"
                       + (f" (did you mean {hint[0]!r}?)" if hint else f" (it has: {', '.join(sorted(benches))})"))
    figures = benches[bench]["figures"]
    if not key:
        return [(bench, f) for f in figures]
    for fig in figures:
        if fig["key"] == key:
            return [(bench, fig)]
    hint = difflib.get_close_matches(key, [f["key"] for f in figures], n=1)
    raise DocError(f"{where}: figure {selector!r} is not in results.json"
                   + (f" (did you mean {bench}/{hint[0]}?)" if hint else ""))


def selection_table(selectors: list[str], data: dict, where: str) -> str:
    chosen = [pair for s in selectors for pair in resolve(s, data, where)]
    rows = [f"| {cell(fig['name'])} | {cell(shown(fig))} | `{bench}` |" for bench, fig in chosen]
    runs: dict[tuple[str, str], list[str]] = {}  # (machine, date) -> benchmarks
    for bench in sorted({bench for bench, _ in chosen}):
        entry = data["benchmarks"][bench]
        runs.setdefault((entry["machine"], entry["date"]), []).append(f"`{bench}`")
    when = "; ".join(f"{machine}, {date} ({', '.join(benches)})" for (machine, date), benches in runs.items())
    return "\n".join(["| figure | value | benchmark |", "|---|---|---|", *rows, "", f"Measured by `make bench`: {when}."])


BLOCK = re.compile(r"(<!-- results:(?P<sel>[^>]*?)-->)(?P<body>.*?)(<!-- /results -->)", re.S)
INLINE = re.compile(r"(<!-- fig: *(?P<sel>[^ >]+) *-->)(?P<body>.*?)(<!-- /fig -->)", re.S)


def line_of(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def render_text(text: str, data: dict, name: str = "<doc>") -> str:
    """``text`` with every generated span re-rendered from ``data``; DocError for unknown figures.

    Spans inside fenced code blocks are examples of the syntax and stay as they are."""
    def in_code(at: int, code: list[tuple[int, int]]) -> bool:
        return any(start <= at < end for start, end in code)

    def block(match: re.Match) -> str:
        if in_code(match.start(), code):
            return match[0]
        selectors = match["sel"].split()
        where = f"{name}:{line_of(text, match.start())}"
        if not selectors:
            raise DocError(f"{where}: a results block names no benchmark or figure")
        return f"{match[1]}\n\n{selection_table(selectors, data, where)}\n\n{match[4]}"

    def inline(match: re.Match) -> str:
        if in_code(match.start(), code):
            return match[0]
        (_, fig), = resolve(match["sel"], data, f"{name}:{line_of(text, match.start())}")
        return f"{match[1]}{shown(fig)}{match[4]}"

    code = [m.span() for m in CODE_FENCE.finditer(text)]
    text = INLINE.sub(inline, text)  # first: one-line values keep the line numbers of what follows
    code = [m.span() for m in CODE_FENCE.finditer(text)]
    return BLOCK.sub(block, text)


def render_docs(data: dict, paths: list[Path], write: bool = True) -> list[str]:
    """Re-render each doc; returns the problems (unknown figures, or docs out of date when not writing)."""
    problems = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        try:
            new = render_text(text, data, path.name)
        except DocError as error:
            problems.append(str(error))
            continue
        if new != text:
            if write:
                with atomic_path(path) as tmp:
                    tmp.write_text(new, encoding="utf-8")
                print(f"rendered {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
            else:
                problems.append(f"{path.name}: generated spans differ from results.json "
                                "(run python benchmarks/run_all.py --render-only)")
    return problems


# ------------------------------------------------------------------- figures typed in by hand
NUM = r"[-+]?\d+(?:\.\d+)?"
DECIMAL = r"[-+]?\d+\.\d+"
RANGE = rf"(?:\s*(?:–|-|to)\s*{NUM})?"
# A number of one of these shapes, outside code and generated spans, is a measured figure that
# must come from results.json: any timing, rate or memory size; a decimal ratio, percentage or
# length; an AP. Whole-number percentages and lengths are usually settings (15 %, 400 px, 2 m)
# and are not flagged; neither is a threshold or goal (a number right after <, >, <=, >=, ≤, ≥,
# "under", "below", "above", "within", "at most", "at least", "up to") nor a setting written as
# "name = value" (f = 991 px).
FIGURE_SHAPES = [
    ("a timing", rf"{NUM}{RANGE}\s?(?:ms|s|min|minutes|seconds|h|hours)(?:/(?:image|pair|step|iter))?(?![\w/])"),
    ("a rate", rf"{NUM}{RANGE}\s?(?:images|pairs|img|it|steps)/s\b"),
    ("a memory size", rf"{NUM}{RANGE}\s?(?:KiB|MiB|GiB|KB|MB|GB)\b"),
    ("a ratio", rf"{DECIMAL}{RANGE}\s?[×x](?![\w])"),
    ("a percentage", rf"{DECIMAL}{RANGE}\s?%"),
    ("a length", rf"{DECIMAL}{RANGE}\s?(?:px|mm|cm|m)\b"),
    ("an AP", rf"\b(?:m?AP|AP50|AP75|APs|APm|APl|AR100)\s+(?:of\s+)?{DECIMAL}"),
]
THRESHOLD = re.compile(r"(?:<|>|<=|>=|≤|≥|=|\bunder|\bbelow|\babove|\bwithin|\bat most|\bat least|\bup to)\s*$")
CODE_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
COMMENT = re.compile(r"<!--.*?-->", re.S)


def _blank(match: re.Match) -> str:
    return re.sub(r"[^\n]", " ", match[0])


def stray_figures(text: str) -> list[tuple[int, str, str]]:
    """Figure-shaped numbers outside code and generated spans: [(line, shape, the text)]."""
    for pattern in (CODE_FENCE, BLOCK, INLINE, COMMENT, INLINE_CODE):
        text = pattern.sub(_blank, text)
    found = {}
    for shape, pattern in FIGURE_SHAPES:
        for match in re.finditer(pattern, text):
            if match.start() > 0 and (text[match.start() - 1].isalnum() or text[match.start() - 1] in "._"):
                continue  # inside a word or a longer number (v2.0, resnet50)
            if THRESHOLD.search(text[max(0, match.start() - 12):match.start()]):
                continue
            found.setdefault(match.start(), (line_of(text, match.start()), shape, match[0].strip()))
    return [found[start] for start in sorted(found)]


def check_docs(data: dict, paths: list[Path]) -> list[str]:
    """Everything wrong with the docs: unknown or stale figures, and figures typed in by hand."""
    problems = render_docs(data, paths, write=False)
    for path in paths:
        for line, shape, text in stray_figures(path.read_text(encoding="utf-8")):
            problems.append(f"{path.name}:{line}: {text!r} looks like {shape} typed in by hand: quote it from "
                            "results.json with <!-- fig: bench_x/key -->...<!-- /fig --> (or drop it)")
    return problems


# ----------------------------------------------------------------------------------- running
@dataclass
class Run:
    figures: list[dict]
    seconds: float
    ok: bool


def run_benchmark(script: Path) -> Run:
    print(f"== {script.stem}", flush=True)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - start
    print(done.stdout, end="")
    if done.returncode != 0:
        print(done.stderr, end="", file=sys.stderr)
    figures = parse_results(done.stdout)
    twice = duplicate_keys(figures)
    if twice:
        print(f"{script.stem}: figures with the same key: {', '.join(twice)} (pass key= to tell them apart)",
              file=sys.stderr)
    print(f"   ({seconds:.0f} s)")
    return Run(figures, seconds, done.returncode == 0 and not twice and bool(figures))


def record(data: dict, bench: str, run: Run, where: str, today: str) -> None:
    """Replace ``bench``'s figures with a successful run's; a failed run keeps the previous ones."""
    if not run.ok and bench in data["benchmarks"]:
        data["benchmarks"][bench]["status"] = "failed"
        return
    data["benchmarks"][bench] = {"date": today, "machine": where, "python": platform.python_version(),
                                 "seconds": round(run.seconds, 1), "status": "ok" if run.ok else "failed",
                                 "figures": run.figures}


def render_all(data: dict, results_md_path: Path = RESULTS_MD, docs: list[Path] | None = None) -> list[str]:
    with atomic_path(results_md_path) as tmp:
        tmp.write_text(results_md(data), encoding="utf-8")
    return render_docs(data, doc_paths() if docs is None else docs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="*", help="benchmark names (e.g. bench_synthgen) to run")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--render-only", action="store_true", help="render RESULTS.md and the docs; run nothing")
    what.add_argument("--check", action="store_true", help="report stale or hand-typed figures in the docs")
    args = parser.parse_args(argv)
    data = load_results()
    if args.check:
        problems = check_docs(data, doc_paths())
        print("\n".join(problems) or "docs agree with results.json")
        return 1 if problems else 0

    failed = []
    if not args.render_only:
        scripts = sorted(HERE.glob("bench_*.py"))
        if args.only:
            unknown = set(args.only) - {s.stem for s in scripts}
            if unknown:
                print(f"no such benchmark: {', '.join(sorted(unknown))} (have: "
                      f"{', '.join(s.stem for s in scripts)})", file=sys.stderr)
                return 2
            scripts = [s for s in scripts if s.stem in args.only]
        else:  # a full run: figures of deleted benchmarks go
            data["benchmarks"] = {b: e for b, e in data["benchmarks"].items() if (HERE / f"{b}.py").is_file()}
        where, today = machine(), datetime.date.today().isoformat()
        for script in scripts:
            run = run_benchmark(script)
            if not run.ok:
                failed.append(script.stem)
            record(data, script.stem, run, where, today)
            save_results(data)  # after each benchmark: a long make bench that stops keeps what it measured
        print(f"wrote {RESULTS_JSON.relative_to(ROOT)}")
    problems = render_all(data)
    print(f"wrote {RESULTS_MD.relative_to(ROOT)}")
    for problem in problems:
        print(problem, file=sys.stderr)
    if failed:
        print(f"failed (previous figures kept): {', '.join(failed)}", file=sys.stderr)
    return 1 if failed or problems else 0


if __name__ == "__main__":
    sys.exit(main())
