"""``python -m synthgen|detect|stereo`` start their tool: the way ``make demo`` runs every step
(``tests/test_demo.py`` runs the demo's steps in-process)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("tool,command", [("synthgen", "generate"), ("detect", "train"), ("stereo", "localize")])
def test_python_m_runs_the_tools_cli(tool, command):
    done = subprocess.run([sys.executable, "-m", tool, command, "--help"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and f"{tool} {command}" in done.stdout.splitlines()[0]
    missing = subprocess.run([sys.executable, "-m", tool, command], cwd=ROOT, capture_output=True, text=True)
    assert missing.returncode == 2 and missing.stderr.strip(), "no arguments: argparse's exit 2 and its message"
