"""Was it the BatchNorm statistics? Each epoch's SRR-Net weights scored with the statistics training kept
and with statistics recomputed for those weights (issue 26).

On the shipped real photos (``data/real/strawberry_coco_1``, imported and split by source photo exactly as
``real_data.py`` does) this trains SRR-Net-n seg **without** precise BN (``--set train.precise_bn=0``: the
trainer as it was before the fix) and keeps every epoch's weights (``--set train.save_period=1``). Each
``epoch<N>.pt`` (its EMA weights, as validation and ``best.pt`` use them) is then scored on the whole val
split three times, by the toolkit's validator (conf 0.001, IoU 0.7, multi-label NMS, 300 detections):

- **running averages**: the BatchNorm statistics as saved (momentum 0.03 running averages of the training
  batches, EMA'd with the weights) — what every SRR-Net checkpoint held before the fix;
- **recomputed**: the same weights, their statistics recomputed on up to 256 training images augmented as
  that epoch trained on them (``harvest.srrnet.train.precise_bn_loader`` +
  ``harvest.engine.batchnorm.recalibrate_batchnorm``: what the trainer now does after every epoch);
- **recomputed, un-augmented**: the same images letterboxed without augmentation (the alternative the
  trainer did not take). No val image is used in any column.

The weights are identical in every column; only the normalisation statistics differ.

    .venv/bin/python benchmarks/bn_probe.py --work /tmp/bn_probe --seed 1 --results docs/results
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import compare_ultralytics as cmp  # noqa: E402
import real_data  # noqa: E402


def score(model, val_set) -> dict:
    import torch

    from harvest.srrnet.val import fitness, validate

    results = validate(model, val_set, torch.device("cpu"), conf=0.001, iou=0.7, max_det=300, multi_label=True,
                       batch=16)
    return {"strawberry box mAP50-95": results["strawberry"]["box"]["mAP50_95"],
            "strawberry mask mAP50-95": results["strawberry"]["mask"]["mAP50_95"],
            "strawberry box mAP50": results["strawberry"]["box"]["mAP50"],
            "all box mAP50-95": results["all"]["box"]["mAP50_95"], "fitness": fitness(results)}


def probe(run: Path, data: Path, imgsz: int, batch: int, images: int) -> list[dict]:
    import torch
    import yaml

    from harvest.datasets.seg_dataset import YoloSegDataset, collate
    from harvest.engine.batchnorm import recalibrate_batchnorm
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.srrnet.ddp import EpochItems
    from harvest.srrnet.train import precise_bn_loader

    cfg = yaml.safe_load((run / "args.yaml").read_text())["config"]
    t = {**cfg["train"], "precise_bn": images, "batch": batch, "workers": 0}
    val_set = YoloSegDataset(data, "val", imgsz, augment=False, verbose=False)
    # the run's training pipeline (its augmentation, seed, mosaic schedule): what the trainer recomputes on
    train_set = YoloSegDataset(data, "train", imgsz, augment=True, augment_cfg=cfg["augment"], seed=int(t["seed"]),
                               verbose=False)
    items = EpochItems(train_set, int(t["epochs"]), int(t["close_mosaic"]))
    plain_set = YoloSegDataset(data, "train", imgsz, augment=False, verbose=False)
    picked = precise_bn_loader(items, 0, t).dataset.indices
    plain = [(collate([plain_set[i] for i in picked[k:k + batch]], mask_stride=4)["images"],)
             for k in range(0, len(picked), batch)]
    rows = []
    files = sorted((run / "weights").glob("epoch*.pt"), key=lambda p: int(re.findall(r"\d+", p.stem)[0]))
    for path in files:
        ckpt = load_checkpoint(path)
        epoch = int(ckpt["epoch"])
        row = {"epoch": epoch, "running averages": score(build_from_checkpoint(ckpt, path), val_set)}
        model = build_from_checkpoint(ckpt, path)
        row["calibration images"] = recalibrate_batchnorm(model, precise_bn_loader(items, epoch - 1, t),
                                                          torch.device("cpu"), images)
        row["recomputed"] = score(model, val_set)
        model = build_from_checkpoint(ckpt, path)
        recalibrate_batchnorm(model, plain, torch.device("cpu"), images)
        row["recomputed, un-augmented images"] = score(model, val_set)
        rows.append(row)
        print(f"epoch {epoch}: strawberry box mAP50-95 {row['running averages']['strawberry box mAP50-95']:.3f} "
              f"(running) → {row['recomputed']['strawberry box mAP50-95']:.3f} (recomputed; "
              f"{row['recomputed, un-augmented images']['strawberry box mAP50-95']:.3f} on un-augmented images)",
              flush=True)
    return rows


def report(rows: list[dict], setup: dict) -> str:
    lines = [f"Real photos `data/real/strawberry_coco_1`, imported as `benchmarks/real_data.py` does (split by source "
             f"photo: {setup['images']['train']} train / {setup['images']['val']} val images). Inputs: SRR-Net-n seg, "
             f"{setup['epochs']} epochs at {setup['imgsz']} px, batch {setup['batch']}, seed {setup['seed']}, "
             f"{setup['threads']} thread, trained with `--set train.precise_bn=0 --set train.save_period=1` "
             f"(commit {setup['training_commit']}). Computed: every score, each epoch's EMA weights on the whole val "
             "split (toolkit validator, conf 0.001, IoU 0.7, multi-label NMS). The columns hold the same weights "
             "with three sets of BatchNorm statistics: the running averages training kept (the checkpoints of "
             f"harvest before issue 26's fix); recomputed on {rows[0]['calibration images'] if rows else 0} "
             "training images augmented as that epoch trained on them (what the trainer does now after every "
             "epoch); recomputed on the same images un-augmented (letterboxed).", "",
             "| epoch | strawberry box mAP50-95: running averages | recomputed | recomputed, un-augmented | "
             "strawberry mask mAP50-95: running averages | recomputed | recomputed, un-augmented |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        a, b, c = r["running averages"], r["recomputed"], r["recomputed, un-augmented images"]
        lines.append(f"| {r['epoch']} | {a['strawberry box mAP50-95']:.3f} | {b['strawberry box mAP50-95']:.3f} | "
                     f"{c['strawberry box mAP50-95']:.3f} | {a['strawberry mask mAP50-95']:.3f} | "
                     f"{b['strawberry mask mAP50-95']:.3f} | {c['strawberry mask mAP50-95']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/harvest_bn_probe")
    parser.add_argument("--source", default=str(real_data.SOURCE))
    parser.add_argument("--versions", type=int, default=1)
    parser.add_argument("--val-fraction", type=float, default=0.2)
    parser.add_argument("--split-seed", type=int, default=0)
    parser.add_argument("--imgsz", type=int, default=256)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--images", type=int, default=256, help="training images the statistics are recomputed on")
    parser.add_argument("--results", default=None, help="folder for bn_probe.{json,md} (docs/results)")
    parser.add_argument("--allow-dirty", action="store_true", help="write --results from uncommitted code (marked)")
    args = parser.parse_args(argv)
    os.environ.update(OMP_NUM_THREADS=str(args.threads), MKL_NUM_THREADS=str(args.threads))
    import torch

    torch.set_num_threads(args.threads)
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    split = real_data.split_counts(work / "fault") if (work / "fault" / "data.yaml").is_file() \
        else real_data.make_data(work, args)
    run = work / "run"
    if not (run / "weights" / f"epoch{args.epochs}.pt").is_file():
        cmp.run_logged([cmp.harvest_cli(), "train", "srrnet", "--data", str(work / "fault"), "--model", "n",
                        "--variant", "seg", "--epochs", str(args.epochs), "--imgsz", str(args.imgsz), "--batch",
                        str(args.batch), "--seed", str(args.seed), "--device", "cpu", "--out", str(run),
                        "--set", "model.arch=yolo11", "--set", "train.precise_bn=0", "--set", "train.save_period=1"],
                       work / "train.log", env=dict(os.environ))
    rows = probe(run, work / "fault", args.imgsz, args.batch, args.images)
    setup = {**split, "epochs": args.epochs, "imgsz": args.imgsz, "batch": args.batch, "seed": args.seed,
             "threads": args.threads, "training_commit": training_commit(run)}
    markdown = report(rows, setup)
    print(markdown)
    if args.results:
        from common import write_result

        write_result(Path(args.results), "bn_probe", {"setup": setup, "epochs": rows}, markdown,
                     threads=args.threads, allow_dirty=args.allow_dirty)
        print(f"wrote {Path(args.results) / 'bn_probe'}.json and .md")
    return 0


def training_commit(run: Path) -> str | None:
    """The git commit the training recorded in its args.yaml: the code that trained."""
    import yaml

    return yaml.safe_load((run / "args.yaml").read_text()).get("git_sha")


if __name__ == "__main__":
    sys.exit(main())
