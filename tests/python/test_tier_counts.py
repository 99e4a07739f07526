"""tests/tier_counts.py reads the closing lines of every runner the test command uses."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("tier_counts", ROOT / "tests/tier_counts.py")
tier_counts = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tier_counts)


def test_cargo_results_are_summed_over_test_binaries():
    log = """
running 3 tests
test a ... ok
test result: ok. 3 passed; 0 failed; 1 ignored; 0 measured; 0 filtered out; finished in 0.01s

test result: FAILED. 10 passed; 2 failed; 0 ignored; 0 measured; 0 filtered out; finished in 1.2s
"""
    assert tier_counts.counts(log) == (13, 2, 1)


def test_pytest_closing_lines_with_and_without_the_rule():
    log = """
....s.F
=========== 1 failed, 5 passed, 1 skipped, 2 warnings in 12.34s ===========
42 passed in 3.01s
2 errors, 1 xfailed, 1 xpassed, 3 deselected in 0.50s\r
"""
    assert tier_counts.counts(log) == (48, 4, 1)


def test_plain_closing_lines_of_the_shell_checks():
    log = "ok - x\nudev: 132 passed, 0 failed\nvcan-selftest: 18 passed, 1 failed\n7 passed, 0 failed, 2 skipped\n"
    assert tier_counts.counts(log) == (157, 1, 2)


def test_lines_that_only_look_alike_do_not_count():
    log = "we passed, 3 failed to start\nsummary: 1 passed, 2 failed because\n"
    assert tier_counts.counts(log) == (0, 0, 0)
