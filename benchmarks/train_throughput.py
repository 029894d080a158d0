"""Training throughput: images/s of `harvest train srrnet` against ultralytics' trainer (YOLO11n-seg).

Same synthetic FaultData (the ultralytics copy has the ripeness column stripped, images are hard
links), same image size, batch, seed, thread count and augmentation schedule (mosaic on: both get
``close_mosaic 0``), CPU. Each trainer runs ``--epochs`` epochs with validation only after the
last one; throughput is measured over the epochs strictly between the first and the last
(the first pays one-off allocations, the last validates):

- SRR-Net: ``time_s`` of those epochs in the run's ``results.csv`` (the epoch loop: data loading,
  augmentation, forward, loss, backward, optimizer and EMA step);
- ultralytics: differences of the cumulative ``time`` column of its ``results.csv`` over the same
  epochs (the same work plus its per-epoch checkpoint save).

images/s = train images × measured epochs / measured seconds. Prints a table and the final line
``ratio srrnet / ultralytics train throughput: X.XX`` (above 1: SRR-Net trains faster). With
ultralytics missing (no ``--ulvenv``), only SRR-Net is measured. On a shared CPU the figures move
with the load: the two runs go one after the other, never in parallel.

    python benchmarks/train_throughput.py --work /tmp/throughput --train 200 --size 256 --imgsz 256 \\
        --batch 16 --epochs 4 --threads 1 --variant srr
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _ultralytics_side import OFFLINE_ENV, ul_offline_settings  # noqa: E402
from compare_ultralytics import harvest_cli, run_logged, strip_ripeness, thread_env  # noqa: E402

HERE = Path(__file__).resolve()


def ul_fit(args) -> None:
    """(ultralytics venv) Train YOLO11n-seg from its YAML with validation only at the end."""
    from ultralytics import YOLO

    project = Path(args.project).resolve()
    ul_offline_settings(project, args.threads)
    YOLO("yolo11n-seg.yaml", task="segment").train(
        data=args.data, epochs=args.epochs, imgsz=args.imgsz, batch=args.batch, seed=args.seed, device="cpu",
        workers=0, pretrained=False, plots=False, amp=False, val=False, close_mosaic=0, project=str(project),
        name="train", exist_ok=True, deterministic=True)


def measured_epochs(epochs: int) -> range:
    """1-based epoch numbers that are timed: all but the first and the last."""
    if epochs < 3:
        raise SystemExit("error: --epochs must be at least 3 (the first and the last epoch are not timed)")
    return range(2, epochs)


def srrnet_seconds(results_csv: Path, epochs: int) -> float:
    rows = {int(r["epoch"]): r for r in csv.DictReader(results_csv.open())}
    return sum(float(rows[e]["time_s"]) for e in measured_epochs(epochs))


def ultralytics_seconds(results_csv: Path, epochs: int) -> float:
    rows = {int(float(r["epoch"].strip())): r for r in csv.DictReader(results_csv.open(), skipinitialspace=True)}
    key = next(k for k in rows[1] if k.strip() == "time")
    return sum(float(rows[e][key]) - float(rows[e - 1][key]) for e in measured_epochs(epochs))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "ul-fit":  # the ultralytics venv's half
        parser = argparse.ArgumentParser(prog="train_throughput.py ul-fit")
        for name, kind in (("--data", str), ("--project", str), ("--epochs", int), ("--imgsz", int),
                           ("--batch", int), ("--seed", int), ("--threads", int)):
            parser.add_argument(name, type=kind, required=True)
        ul_fit(parser.parse_args(argv[1:]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/train_throughput")
    parser.add_argument("--data", default=None, help="existing FaultData folder (default: synthesise one)")
    parser.add_argument("--train", type=int, default=200, help="synthetic train images (when no --data)")
    parser.add_argument("--size", default="256", help="synthetic image size (when no --data)")
    parser.add_argument("--imgsz", type=int, default=256)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--epochs", type=int, default=4, help="epochs per trainer (>= 3; first and last not timed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads for each trainer")
    parser.add_argument("--variant", default="srr", help="SRR-Net variant: srr | seg | det")
    parser.add_argument("--ulvenv", default="/work/ulvenv", help="venv with ultralytics ('' to skip it)")
    parser.add_argument("--results", default=None, help="folder for train_throughput.md/.json")
    args = parser.parse_args(argv)
    measured = measured_epochs(args.epochs)
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.data:
        data = Path(args.data).resolve()
    else:
        data = work / "fault"
        if data.exists():
            shutil.rmtree(data)
        run_logged([harvest_cli(), "data", "synth", "fault", "--out", str(data), "--train", str(args.train),
                    "--val", "8", "--size", args.size, "--seed", str(args.seed)], work / "synth.log")
    train_images = sum(1 for p in (data / "images" / "train").iterdir() if p.is_file())

    rows = []
    run_dir = work / "srrnet"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_logged([harvest_cli(), "train", "srrnet", "--data", str(data), "--model", "n", "--variant", args.variant,
                "--epochs", str(args.epochs), "--imgsz", str(args.imgsz), "--batch", str(args.batch),
                "--seed", str(args.seed), "--device", "cpu", "--out", str(run_dir),
                f"--set=val.every={args.epochs + 1}", "--set=train.close_mosaic=0"],
               work / "srrnet.log", env=thread_env(args.threads))
    seconds = srrnet_seconds(run_dir / "results.csv", args.epochs)
    rows.append({"trainer": f"harvest train srrnet (SRR-Net-n {args.variant})", "seconds": round(seconds, 2),
                 "images_per_s": round(train_images * len(measured) / seconds, 3)})

    python = Path(args.ulvenv) / "bin" / "python" if args.ulvenv else None
    if python is not None and python.exists():
        project = work / "ultralytics"
        if project.exists():
            shutil.rmtree(project)
        ul_data = work / "fault_ul"
        strip_ripeness(data, ul_data)
        env = thread_env(args.threads)
        env.update(OFFLINE_ENV)
        env["YOLO_CONFIG_DIR"] = str(project / "settings")
        run_logged([str(python), str(HERE), "ul-fit", "--data", str(ul_data / "data.yaml"), "--project",
                    str(project), "--epochs", str(args.epochs), "--imgsz", str(args.imgsz), "--batch",
                    str(args.batch), "--seed", str(args.seed), "--threads", str(args.threads)],
                   work / "ultralytics.log", env=env)
        seconds = ultralytics_seconds(project / "train" / "results.csv", args.epochs)
        rows.append({"trainer": "ultralytics YOLO11n-seg (yolo11n-seg.yaml)", "seconds": round(seconds, 2),
                     "images_per_s": round(train_images * len(measured) / seconds, 3)})
    else:
        print(f"note: no ultralytics venv at {args.ulvenv!r}: SRR-Net only, no ratio", file=sys.stderr)

    header = (f"training throughput, CPU, {args.threads} thread(s): {train_images} train images, imgsz "
              f"{args.imgsz}, batch {args.batch}, mosaic on, epochs {measured.start}-{measured.stop - 1} of "
              f"{args.epochs} timed")
    lines = [header, "", "| trainer | timed seconds | images/s |", "|---|---|---|"]
    lines += [f"| {r['trainer']} | {r['seconds']:.1f} | {r['images_per_s']:.2f} |" for r in rows]
    report = {"setup": {"train_images": train_images, "imgsz": args.imgsz, "batch": args.batch,
                        "epochs": args.epochs, "timed_epochs": list(measured), "threads": args.threads,
                        "seed": args.seed, "variant": args.variant, "mosaic": True, "device": "cpu"},
              "rows": rows}
    if len(rows) == 2:
        report["ratio"] = round(rows[0]["images_per_s"] / rows[1]["images_per_s"], 3)
        lines += ["", f"ratio srrnet / ultralytics train throughput: {report['ratio']:.2f}"]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.results:
        from common import write_result

        md_path = write_result(Path(args.results), "train_throughput", report, text, threads=args.threads)[1]
        print(f"wrote {md_path} and .json")


if __name__ == "__main__":
    main()
