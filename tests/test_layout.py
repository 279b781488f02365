"""The architecture's import rules (STYLE.md): imports point one way, and stereo stays torch-free."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imports(path: Path):
    """(module, is_top_level) for every import statement of a source file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = {id(node) for node in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], id(node) in top
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0], id(node) in top


def offending(package: str, forbidden: set[str], lazy_ok_in: tuple[str, ...] = ()):
    for path in sorted((ROOT / package).rglob("*.py")):
        for module, top_level in imports(path):
            if module in forbidden and not (path.name in lazy_ok_in and not top_level):
                yield f"{path.relative_to(ROOT)} imports {module}"


def test_shared_package_imports_none_of_the_three():
    assert list(offending("synthloc", {"synthgen", "detect", "stereo", "torch", "torchvision"})) == []


def test_synthgen_imports_neither_detect_nor_stereo_nor_torch():
    assert list(offending("synthgen", {"detect", "stereo", "torch", "torchvision"})) == []


def test_stereo_knows_detections_only_as_data():
    # Only the CLI may compose stereo with a detector, lazily, for --checkpoint.
    forbidden = {"detect", "torch", "torchvision"}
    assert list(offending("stereo", forbidden, lazy_ok_in=("cli.py",))) == []


def test_detect_does_not_import_stereo():
    assert list(offending("detect", {"stereo"})) == []


def test_stereo_cli_starts_without_torch():
    code = ("import sys, stereo.cli, synthgen.cli; "
            "bad = [m for m in ('torch', 'torchvision', 'detect') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
