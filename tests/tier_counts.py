#!/usr/bin/env python3
"""Passed, failed and skipped counts of one tier's log, as `tests/run-all.sh` reports them.

    tests/tier_counts.py LOG          # prints "PASSED FAILED SKIPPED"

It reads the closing lines every runner of ours prints, wherever they are in the log (the
vcan tier's log holds cargo's and pytest's, one after the other):
- cargo test / libtest: `test result: ok. 12 passed; 0 failed; 3 ignored; ...`
- pytest: `3 failed, 39 passed, 2 skipped in 12.34s` (with or without the `===` rule);
  errors count as failed, xfailed as passed, xpassed as failed, deselected not at all
- the project's shell checks: `NAME: 19 passed, 0 failed` alone on a line
"""
import re
import sys

CARGO = re.compile(r"test result: \w+\. (\d+) passed; (\d+) failed; (\d+) ignored")
PYTEST_LINE = re.compile(r"^=*\s*((?:\d+ \w+(?:, )?)+) in [\d.]+s")
PYTEST_ITEM = re.compile(r"(\d+) (passed|failed|skipped|errors?|xfailed|xpassed|warnings?|deselected)")
PLAIN = re.compile(r"^(?:[\w.-]+: )?(\d+) passed, (\d+) failed(?:, (\d+) skipped)?\s*$")


def counts(text):
    passed = failed = skipped = 0
    for line in text.splitlines():
        # Runners in the VM print through a serial console: strip its carriage returns.
        line = line.strip("\r").strip()
        m = CARGO.search(line)
        if m:
            passed += int(m.group(1))
            failed += int(m.group(2))
            skipped += int(m.group(3))
            continue
        m = PYTEST_LINE.match(line)
        if m:
            for n, kind in PYTEST_ITEM.findall(m.group(1)):
                n = int(n)
                if kind in ("passed", "xfailed"):
                    passed += n
                elif kind in ("failed", "error", "errors", "xpassed"):
                    failed += n
                elif kind == "skipped":
                    skipped += n
            continue
        m = PLAIN.match(line)
        if m:
            passed += int(m.group(1))
            failed += int(m.group(2))
            skipped += int(m.group(3) or 0)
    return passed, failed, skipped


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    with open(argv[1], encoding="utf-8", errors="replace") as f:
        p, fl, s = counts(f.read())
    print(p, fl, s)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
