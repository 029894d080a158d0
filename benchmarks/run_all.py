"""Run every benchmark in benchmarks/ and write one markdown report.

    python benchmarks/run_all.py                          # all, defaults → benchmarks/REPORT.md
    python benchmarks/run_all.py --quick --out /tmp/r.md  # smoke run: --quick to scripts that take it
    /work/ulvenv/bin/python benchmarks/run_all.py --only latency   # with the YOLO11n-seg baseline
    python benchmarks/run_all.py --skip compare_ultralytics --args latency="--imgsz 320"
    python benchmarks/run_all.py --out docs/results --skip compare_ultralytics fuzz   # the README's figures

``--out DIR`` (a folder): the report is ``DIR/benchmarks.md`` and every script whose ``--help``
lists ``--results`` also gets ``--results DIR``, so it writes its own ``<name>.json``/``.md`` there
(with the machine, load, versions and commit: ``harvest/engine/provenance.py``).

A benchmark is any ``benchmarks/*.py`` except this file, ``common.py`` and names starting with
``_``. Each runs in its own process (``--python``, default this interpreter) from the repository
root; its output goes into the report verbatim, with the command, exit status and wall time.
``--quick`` is passed only to scripts whose ``--help`` lists it. Benchmarks print ratios against a
baseline measured in the same run; nothing here passes or fails.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

NOT_BENCHMARKS = {"run_all.py", "common.py"}


def discover(folder: Path = HERE) -> list[Path]:
    """The benchmark scripts in ``folder``, by name."""
    return sorted(p for p in folder.glob("*.py") if p.name not in NOT_BENCHMARKS and not p.name.startswith("_"))


def supports(python: str, script: Path, env: dict, option: str) -> bool:
    """Whether ``script --help`` lists ``option``."""
    try:
        proc = subprocess.run([python, str(script), "--help"], capture_output=True, text=True, timeout=120,
                              cwd=HERE.parent, env=env)
    except subprocess.TimeoutExpired:
        return False
    return proc.returncode == 0 and option in proc.stdout


def run_one(python: str, script: Path, extra: list[str], timeout: float, env: dict) -> dict:
    """Run one benchmark; returns its command, exit status, wall seconds and combined output."""
    cmd = [python, str(script.relative_to(HERE.parent)), *extra]
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=HERE.parent, env=env)
        code, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        code = "timeout"
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        err = f"stopped after {timeout:.0f} s (--timeout)"
    # deprecation chatter of torch.jit and friends is noise in a report; real errors stay
    err_lines = [ln for ln in (err or "").splitlines()
                 if "Warning" not in ln and not ln.strip().startswith("warnings.warn")]
    return {"name": script.stem, "command": " ".join(shlex.quote(c) for c in cmd), "code": code,
            "seconds": time.perf_counter() - start, "stdout": out.rstrip(), "stderr": "\n".join(err_lines).rstrip()}


def report(results: list[dict], python: str) -> str:
    """The markdown report of ``results``."""
    from common import machine_lines
    from harvest.engine.provenance import provenance, provenance_line

    lines = ["# harvest benchmark report", "",
             f"{datetime.datetime.now().isoformat(timespec='seconds')}, interpreter `{python}`  "]
    lines += [line + "  " for line in machine_lines()]
    lines += [provenance_line(provenance()) + "  "]
    lines += ["", "| benchmark | exit | wall s |", "|---|---|---|"]
    lines += [f"| [{r['name']}](#{r['name'].replace('_', '-')}) | {r['code']} | {r['seconds']:.0f} |" for r in results]
    for r in results:
        lines += ["", f"## {r['name']}", "", f"`{r['command']}` (exit {r['code']}, {r['seconds']:.0f} s)", "",
                  "```text", r["stdout"] or "(no output)", "```"]
        if r["stderr"]:
            lines += ["", "stderr:", "", "```text", r["stderr"][-4000:], "```"]
    return "\n".join(lines) + "\n"


def parse_args_option(items: list[str]) -> dict[str, list[str]]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"error: --args expects NAME=\"ARGS\", got '{item}'")
        out[name.strip().removesuffix(".py")] = shlex.split(value)
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "REPORT.md",
                        help="markdown report to write, or a folder (report DIR/benchmarks.md, --results DIR "
                             "passed to the benchmarks that take it)")
    parser.add_argument("--python", default=sys.executable, help="interpreter that runs the benchmarks")
    parser.add_argument("--only", nargs="*", default=None, help="benchmark names to run (default: all)")
    parser.add_argument("--skip", nargs="*", default=[], help="benchmark names to leave out")
    parser.add_argument("--args", action="append", default=[], metavar='NAME="ARGS"',
                        help="extra arguments for one benchmark, e.g. latency=\"--imgsz 320\" (repeatable)")
    parser.add_argument("--quick", action="store_true", help="pass --quick to benchmarks that accept it")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per benchmark")
    args = parser.parse_args(argv)

    extra = parse_args_option(args.args)
    scripts = discover()
    known = {s.stem for s in scripts}
    for name in [*(args.only or []), *args.skip, *extra]:
        if name.removesuffix(".py") not in known:
            raise SystemExit(f"error: no benchmark '{name}'; found: {', '.join(sorted(known))}")
    wanted = {n.removesuffix(".py") for n in args.only} if args.only else known
    wanted -= {n.removesuffix(".py") for n in args.skip}
    env = dict(os.environ)
    # the benchmarks import harvest from this checkout, whichever interpreter runs them
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), *filter(None, [env.get("PYTHONPATH")])])
    results_dir = args.out if args.out.suffix.lower() != ".md" else None
    report_path = results_dir / "benchmarks.md" if results_dir is not None else args.out
    results = []
    for script in scripts:
        if script.stem not in wanted:
            continue
        script_args = list(extra.get(script.stem, []))
        if args.quick and supports(args.python, script, env, "--quick"):
            script_args.append("--quick")
        if results_dir is not None and "--results" not in script_args and supports(args.python, script, env,
                                                                                    "--results"):
            script_args += ["--results", str(results_dir)]
        print(f"running {script.name} {' '.join(script_args)}".rstrip(), flush=True)
        result = run_one(args.python, script, script_args, args.timeout, env)
        print(f"  exit {result['code']} after {result['seconds']:.0f} s", flush=True)
        results.append(result)
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(report(results, args.python), encoding="utf-8")
    print(f"wrote {report_path}")


if __name__ == "__main__":
    main()
