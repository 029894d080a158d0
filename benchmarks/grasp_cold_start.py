"""Grasp classifier cold start: validation accuracy per epoch with and without precise BatchNorm.

Two settings on the same data, seed and budget, one after the other:

- ``precise_bn 0``: evaluation with BatchNorm's running averages (the default before issue 11);
- ``precise_bn 512`` (the default now): BatchNorm statistics recomputed on the un-augmented
  training frames before each evaluation (``harvest/engine/batchnorm.py``).

Two budgets (``--budget small``: the issue's 90/45 frames at 160 px, 15 epochs, batch 16;
``--budget long``: 300/120 frames at 128x96, 60 epochs, batch 32, EMA — the README's grasp figure).
Writes ``<results>/grasp_cold_start_<budget>.{json,md}`` with the per-epoch curves:

    python benchmarks/grasp_cold_start.py --budget small --results docs/results
    python benchmarks/grasp_cold_start.py --budget long --results docs/results
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import markdown_table, write_result  # noqa: E402

BUDGETS = {
    "small": {"data": ["--train", "90", "--val", "45", "--size", "160", "--seed", "2"],
              "train": ["--epochs", "15", "--imgsz", "96", "--batch", "16", "--seed", "0"]},
    "long": {"data": ["--train", "300", "--val", "120", "--size", "128x96", "--seed", "0"],
             "train": ["--epochs", "60", "--imgsz", "96", "--batch", "32", "--seed", "0",
                       "--set", "train.ema=true", "--set", "train.ema_tau=100"]},
}
SETTINGS = {"precise_bn 0 (before)": 0, "precise_bn 512 (default)": 512}


def harvest(*args: str, threads: int) -> None:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), CI="true")
    exe = Path(sys.executable).with_name("harvest")
    cmd = [str(exe) if exe.exists() else "harvest", *args]
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)


def accuracies(run: Path) -> list[float]:
    with open(run / "results.csv", newline="") as fh:
        return [float(row["val_accuracy"]) for row in csv.DictReader(fh)]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", choices=sorted(BUDGETS), default="small")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--work", type=Path, default=None, help="scratch folder (default: a temp folder)")
    parser.add_argument("--results", type=Path, default=None, help="write grasp_cold_start_<budget>.json/.md here")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="grasp_cold_"))
    budget = BUDGETS[args.budget]
    data = work / "data"
    if data.exists():
        shutil.rmtree(data)
    harvest("data", "synth", "grasp", "--out", str(data), *budget["data"], threads=args.threads)
    curves = {}
    for label, images in SETTINGS.items():
        run = work / f"run_{images}"
        if run.exists():
            shutil.rmtree(run)
        harvest("train", "grasp", "--data", str(data), *budget["train"], "--out", str(run),
                "--set", f"train.precise_bn={images}", threads=args.threads)
        curves[label] = accuracies(run)
        print(f"{label}: " + " ".join(f"{a:.3f}" for a in curves[label]), flush=True)
    epochs = len(next(iter(curves.values())))
    rows = [[label, *(f"{c[e]:.3f}" for e in (0, 1, 2, 3)), f"{c[-1]:.3f}", f"{max(c):.3f}",
             next((e + 1 for e, a in enumerate(c) if a >= 0.6), "never")] for label, c in curves.items()]
    table = markdown_table(["setting", "epoch 1", "epoch 2", "epoch 3", "epoch 4", f"last (epoch {epochs})",
                            "best", "first epoch >= 0.6"], rows)
    print(table)
    if args.results:
        command = ("harvest data synth grasp " + " ".join(budget["data"]) + "; harvest train grasp "
                   + " ".join(budget["train"]) + " --set train.precise_bn=N")
        md = (f"Budget `{args.budget}`: `{command}`; {args.threads} thread(s). Validation accuracy per epoch "
              "(all columns computed).\n\n" + table)
        write_result(args.results, f"grasp_cold_start_{args.budget}",
                     {"budget": args.budget, "command": command, "curves": curves}, md, threads=args.threads)


if __name__ == "__main__":
    main()
