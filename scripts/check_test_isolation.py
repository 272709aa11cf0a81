"""Run every test file of the default suite alone, each in a fresh process.

A test that passes in the whole suite only because another one filled a cache (e.g. of
compiled functions) fails here. The whole suite also runs in a random order in every
default run (``pytest-randomly``, part of the test extras; the seed is printed, and
``-p randomly -p "randomly_seed=N"`` repeats an order). Usage::

    python scripts/check_test_isolation.py            # every file of tests/
    python scripts/check_test_isolation.py tests/test_batch.py tests/test_api.py

Prints each file's result and exits non-zero if any failed.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    files = [Path(a) for a in argv] or sorted((ROOT / "tests").glob("test_*.py"))
    failed = []
    for path in files:
        start = time.perf_counter()
        run = subprocess.run(
            # ``-n 0``: in this process, not on the suite's pytest-xdist workers.
            [sys.executable, "-m", "pytest", "-q", "-x", "-n", "0", str(path)],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        last = (run.stdout.strip().splitlines() or ["(no output)"])[-1]
        print(f"{path.name:28s} {time.perf_counter() - start:6.1f} s  {last}", flush=True)
        if run.returncode not in (0, 5):  # 5: no tests collected (all deselected)
            failed.append(path.name)
            print(run.stdout[-3000:], run.stderr[-2000:], sep="\n")
    print("all files pass alone" if not failed else f"failed alone: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
