"""The long fuzz run of issue 7: the properties of tests/test_fuzz_parsers.py with many more examples.

    python benchmarks/fuzz.py                      # 5000 examples per parser (~10-20 min on 1 core)
    python benchmarks/fuzz.py --examples 500 -k slip

Each parser (label rows, SlipData CSV, Labelme JSON, COCO results, trials CSV, --set overrides,
image headers) is fed near-valid and random inputs; only ``HarvestError`` or returned problems
may come out. The short run in ``make test`` uses the same properties with 120 fixed examples.
Prints one line per property (examples, seconds, outcome) and the baseline: the short run's
example count, so the ratio says how much deeper this run went. Hypothesis keeps any failing
example in ``.hypothesis/`` and replays it first on the next run.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHORT_RUN_EXAMPLES = 120  # tests/test_fuzz_parsers.py's default


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=5000, help="Hypothesis examples per property.")
    parser.add_argument("-k", default=None, help="Only properties whose name contains this (pytest -k).")
    args = parser.parse_args()

    env = {**os.environ, "HARVEST_FUZZ_EXAMPLES": str(args.examples), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "pytest", str(ROOT / "tests" / "test_fuzz_parsers.py"), "-q", "-rA",
               "--durations=0", "--hypothesis-show-statistics"]
    if args.k:
        command += ["-k", args.k]
    start = time.perf_counter()
    proc = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start

    durations = {}
    for match in re.finditer(r"^\s*([\d.]+)s call\s+\S+::(\w+)", proc.stdout, re.M):
        durations[match.group(2)] = float(match.group(1))
    outcomes = dict((name, state) for state, name in re.findall(r"^(PASSED|FAILED|ERROR) \S+::(\w+)", proc.stdout, re.M))
    print(f"fuzz run: {args.examples} examples per property "
          f"(baseline: the short run's {SHORT_RUN_EXAMPLES}, x{args.examples / SHORT_RUN_EXAMPLES:.1f})")
    print(f"{'property':60s} {'seconds':>8s}  outcome")
    for name in sorted(set(durations) | set(outcomes)):
        print(f"{name:60s} {durations.get(name, float('nan')):8.1f}  {outcomes.get(name, '?')}")
    print(f"total {seconds:.0f} s")
    failed = [n for n, s in outcomes.items() if s != "PASSED"]
    if failed:  # show the falsifying examples hypothesis printed
        print(proc.stdout[-6000:])
        print(proc.stderr[-2000:], file=sys.stderr)
    return 1 if failed or proc.returncode not in (0, 5) else 0


if __name__ == "__main__":
    sys.exit(main())
