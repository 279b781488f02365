"""How many hostile calls the bad-input suite makes: the rows of ``tests/test_bad_input.py``.

Not a speed figure: the count that the README's reliability paragraph quotes, taken from the
table itself so that it is never typed in. Counting imports the table (each row is one command
line with its expected exit code, message and untouched files); nothing is run. Printed in all,
per command-line tool, and by where the rows come from: the bad-input audit (issue 12), the
commands and options added after it, and the rows generated from every command's file arguments.
"""

from __future__ import annotations

import importlib.util
import sys
from collections import Counter
from pathlib import Path

from _common import result

SUITE = Path(__file__).resolve().parents[1] / "tests" / "test_bad_input.py"


def load_suite():
    spec = importlib.util.spec_from_file_location("test_bad_input", SUITE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def main() -> None:
    suite = load_suite()
    cases = suite.all_cases()
    result("bad-input cases", len(cases), "cases")
    for tool, count in sorted(Counter(c.argv[0] for c in cases).items()):
        result(f"bad-input cases: {tool}", count, "cases")
    result("bad-input cases from the audit (issue 12)", len(suite.ISSUE_CASES), "cases", key="from_the_audit")
    result("bad-input cases of commands and options added after the audit", len(suite.LATER_CASES), "cases",
           key="added_after_the_audit")
    result("bad-input cases generated from the commands' file arguments", len(suite.generated_cases()), "cases",
           key="generated")


if __name__ == "__main__":
    main()
