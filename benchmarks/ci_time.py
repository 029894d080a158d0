"""How long CI takes: ``.ci/run`` on a fresh clone, the install included (issue 25, item 5).

    .venv/bin/python benchmarks/ci_time.py --clone /tmp/ci_clone --results docs/results

clones this checkout's HEAD into ``--clone`` (a new folder), runs ``.ci/run`` there (``make test``,
which creates the venv and installs the toolkit with its extras, then ``make test-slow``), and writes
``ci.{json,md}``: the commit measured, the wall time of the whole run and of each stage (install,
fast suite, slow suite, from the log's pytest summaries), pass/skip/fail counts, the exit status, the
CPU and the load average before and after. ``--log LOG --times TIMES`` reports a run made by hand
with the same steps instead (TIMES: the ``start``/``end`` lines this script writes beside its log).

One run on one machine; a second process on the machine lengthens it (the load is recorded).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import cpu_model, load_average, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
GOAL_MIN = 40.0
# pytest's last line: "1089 passed, 12 skipped, 22 deselected, 3 warnings in 1703.21s (0:28:23)"
SUMMARY = re.compile(r"^=*\s*(?P<counts>(?:\d+ \w+(?:, )?)+) in (?P<seconds>[\d.]+)s")


def run_ci(clone: Path, log: Path, times: Path) -> None:
    if clone.exists():
        raise SystemExit(f"error: {clone} exists; give a new folder")
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
    sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=clone, capture_output=True, text=True).stdout.strip()
    start, load0 = time.time(), load_average()
    with open(log, "w") as fh:
        rc = subprocess.run([".ci/run"], cwd=clone, stdout=fh, stderr=subprocess.STDOUT).returncode
    end, load1 = time.time(), load_average()
    times.write_text(f"start {start:.0f} commit {sha} load {load0}\nend {end:.0f} rc={rc} load {load1}\n")


def read_times(path: Path) -> dict:
    """The start/end lines: epoch seconds (or an ISO stamp), the commit, the exit status, the loads."""
    text = path.read_text()
    start = re.search(r"start (\S+) commit (\w+) load ([\d. /,()]+)", text)
    end = re.search(r"end (\S+) rc=(\d+)(?: seconds=(\d+))? load ([\d. /,()]+)", text)
    if not start or not end:
        raise SystemExit(f"error: {path}: no 'start ...' and 'end ...' lines")

    def stamp(value: str) -> float:
        if re.fullmatch(r"[\d.]+", value):
            return float(value)
        from datetime import datetime

        return datetime.fromisoformat(value.replace("Z", "+00:00")).timestamp()

    seconds = float(end.group(3)) if end.group(3) else stamp(end.group(1)) - stamp(start.group(1))
    return {"commit": start.group(2), "seconds": seconds, "exit_status": int(end.group(2)),
            "load_before": start.group(3).strip(), "load_after": end.group(4).strip()}


def stages(log: Path) -> list[dict]:
    """Each pytest run of the log (make test, then make test-slow): its counts and seconds."""
    out = []
    for line in log.read_text(errors="replace").splitlines():
        match = SUMMARY.match(line.strip())
        if match:
            counts = {kind: int(n) for n, kind in re.findall(r"(\d+) (\w+)", match.group("counts"))}
            out.append({"seconds": float(match.group("seconds")), **counts})
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clone", default=None, help="new folder for the fresh clone (runs .ci/run there)")
    parser.add_argument("--log", default=None, help="with --times: report this run's log instead of running")
    parser.add_argument("--times", default=None)
    parser.add_argument("--results", default=None, help="folder for ci.{json,md} (docs/results)")
    parser.add_argument("--note", default="", help="a sentence for the report (e.g. what else ran meanwhile)")
    args = parser.parse_args(argv)
    if args.log and args.times:
        log, times = Path(args.log), Path(args.times)
    elif args.clone:
        clone = Path(args.clone)
        log, times = clone.with_name(clone.name + ".log"), clone.with_name(clone.name + ".times")
        run_ci(clone, log, times)
    else:
        raise SystemExit("error: give --clone DIR (run it) or --log LOG --times TIMES (report a run)")
    run = read_times(times)
    parts = stages(log)
    names = ["make test: the fast suite", "make test-slow: the slow suite"][:len(parts)]
    tested = sum(p["seconds"] for p in parts)
    # what `make test` alone costs (the venv, the install, the fast suite): the run less the later stages
    make_test = run["seconds"] - sum(p["seconds"] for p in parts[1:])
    data = {**run, "minutes": run["seconds"] / 60, "make_test_minutes": make_test / 60, "goal_minutes": GOAL_MIN,
            "met": make_test / 60 < GOAL_MIN,
            "stages": dict(zip(names, parts)), "install_and_overhead_seconds": run["seconds"] - tested,
            "cpu": cpu_model(), "note": args.note, "command": ".ci/run on a fresh git clone (make test creates .venv and installs "
                                           "the toolkit with its dev, export and openvino extras)"}
    rows = [f"| {name} | {p['seconds'] / 60:.1f} | {p.get('passed', 0)} | {p.get('skipped', 0)} | "
            f"{p.get('failed', 0)} | {p.get('deselected', 0)} |" for name, p in zip(names, parts)]
    markdown = "\n".join([
        f"`.ci/run` on a fresh clone of commit {run['commit'][:10]}, install included: {data['minutes']:.1f} min in all, "
        f"exit status {run['exit_status']}; `make test` alone (venv, install, fast suite): "
        f"**{data['make_test_minutes']:.1f} min** (goal < {GOAL_MIN:.0f}: {'met' if data['met'] else 'not met'}); "
        f"on {data['cpu']}; load average {run['load_before']} before, {run['load_after']} after.",
        "",
        "Inputs: the commit and the machine. Computed: every other column (pytest's own summary lines).",
        "",
        "| stage | minutes | passed | skipped | failed | deselected |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"The rest ({data['install_and_overhead_seconds'] / 60:.1f} min) is the clone's venv, the install and "
        "pytest's start-up and collection.",
        *(["", args.note] if args.note else []),
    ])
    print(markdown)
    if args.results:
        write_result(Path(args.results), "ci", data, markdown, threads=None)
        print(f"wrote {Path(args.results) / 'ci'}.md and .json")


if __name__ == "__main__":
    main()
