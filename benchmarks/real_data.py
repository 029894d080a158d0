"""Does SRR-Net hold on real photos? harvest against ultralytics on the shipped real strawberry photos.

The data: ``data/real/strawberry_coco_1`` (a public Roboflow export, MIT; 324 source photos in three
exported versions each). This script takes ``--versions`` of each source (default 1: the first by file
name), imports them with ``harvest data coco --val-fraction`` — which splits **by source photo**
(Roboflow's ``<source>_jpg.rf.<hash>`` names) — and trains, for every seed, SRR-Net-n seg against
ultralytics yolo11n-seg and SRR-Net-26-n seg against yolo26n-seg with the same images, split, epochs,
imgsz, batch, seed and optimizer steps (``nbs`` = batch), CPU. Every run is scored by the toolkit's
evaluator (``harvest eval srrnet --single-label`` / ``harvest eval detections``, conf 0.001, IoU 0.7) on
the whole val split; the report gives strawberry and all-class box / mask mAP50-95 as mean ± SD over the
seeds, and each tool's per-epoch validation curve (its own validator, all-class box mAP50-95) with the
largest epoch-to-epoch relative drop after the warm-up, in one plot. YOLO26 runs are also scored with
both heads (``compare_ultralytics.score_heads``: harvest's default is the one-to-one head's top-k,
ultralytics 8.4's the one-to-many head + NMS), so the family is compared like for like; train the
harvest side with ``--set val.one_to_many=true`` to log its one-to-many head's curve too.

    .venv/bin/python benchmarks/real_data.py --work /tmp/real_data --seeds 0,1,2 --results docs/results

The training half is ``compare_ultralytics.py``'s (ultralytics runs in its own venv, ``--ulvenv``).
Runs already scored in ``--work`` are reused (``--force`` retrains).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import compare_ultralytics as cmp  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SOURCE = REPO / "data" / "real" / "strawberry_coco_1"
PAIRS = {"yolo11": ("srrnet-n seg", "yolo11n-seg nbs=batch"), "yolo26": ("srrnet26-n seg", "yolo26n-seg nbs=batch")}
# the ablation behind the fix: harvest <= 0.4's schedule (warm up to the full rate over >= 100 steps, then decay)
ABLATION = "srrnet-n seg old warm-up"
cmp.CONFIGS[ABLATION] = cmp.Config("harvest", "yolo11", "seg",
                                   sets=("train.warmup_shape=before_decay", "train.warmup_min_steps=100"))
# the lead docs/training.md left open: ultralytics 8.4's assigner widens GT sides below 16 px for YOLO11 too
FLOOR = "srrnet-n seg min_box_side 16"
cmp.CONFIGS[FLOOR] = cmp.Config("harvest", "yolo11", "seg", sets=("loss.min_box_side=16",))
IMPORT = ["--classes", "R_strawberry=strawberry,people=hand", "--names", "strawberry,hand",
          "--ripeness-map", "R_strawberry=1.0"]


def subset(source: Path, dst: Path, versions: int) -> Path:
    """A COCO file (and hard-linked images) with the first ``versions`` exported versions of every source photo."""
    doc = json.loads((source / "_annotations.coco.json").read_text())
    chosen: dict[str, list[dict]] = {}
    for image in sorted(doc["images"], key=lambda entry: entry["file_name"]):
        group = re.sub(r"_jpg\.rf\.[0-9a-f]+\.jpg$", "", image["file_name"])
        if len(chosen.setdefault(group, [])) < versions:
            chosen[group].append(image)
    keep = {image["id"] for images in chosen.values() for image in images}
    doc["images"] = [image for image in doc["images"] if image["id"] in keep]
    doc["annotations"] = [a for a in doc["annotations"] if a["image_id"] in keep]
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for image in doc["images"]:
        cmp_link(source / image["file_name"], dst / image["file_name"])
    (dst / "_annotations.coco.json").write_text(json.dumps(doc))
    return dst / "_annotations.coco.json"


def cmp_link(src: Path, dst: Path) -> None:
    try:
        dst.hardlink_to(src)
    except OSError:
        shutil.copy2(src, dst)


def make_data(work: Path, args) -> dict:
    """``work/fault`` (the toolkit's import, split by source) and ``work/fault_ul`` (ultralytics' copy)."""
    annotations = subset(Path(args.source), work / "source", args.versions)
    data = work / "fault"
    if data.exists():
        shutil.rmtree(data)
    cmp.run_logged([cmp.harvest_cli(), "data", "coco", str(annotations), "--images", str(annotations.parent),
                    "--out", str(data), *IMPORT, "--val-fraction", str(args.val_fraction),
                    "--seed", str(args.split_seed)], work / "import.log")
    cmp.strip_ripeness(data, work / "fault_ul")
    return split_counts(data)


def split_counts(data: Path) -> dict:
    """Images and source photos per split of an imported dataset; exits if a source is on both sides."""
    counts = {split: len(list((data / "images" / split).iterdir())) for split in ("train", "val")}
    sources = {split: len({re.sub(r"_jpg\.rf\.[0-9a-f]+$", "", p.stem) for p in (data / "images" / split).iterdir()})
               for split in ("train", "val")}
    shared = {re.sub(r"_jpg\.rf\.[0-9a-f]+$", "", p.stem) for p in (data / "images" / "train").iterdir()} & \
        {re.sub(r"_jpg\.rf\.[0-9a-f]+$", "", p.stem) for p in (data / "images" / "val").iterdir()}
    if shared:
        raise SystemExit(f"error: {len(shared)} source photos are on both sides of the split, e.g. {sorted(shared)[0]}")
    return {"images": counts, "source_photos": sources}


# each tool's per-epoch validation, as logged by its own validator: (harvest results.csv column, ultralytics one)
CURVE_COLUMNS = {"box mAP50": ("val_box_mAP50", "metrics/mAP50(B)"),
                 "box mAP50-95": ("val_box_mAP50_95", "metrics/mAP50-95(B)"),
                 "mask mAP50": ("val_mask_mAP50", "metrics/mAP50(M)"),
                 "mask mAP50-95": ("val_mask_mAP50_95", "metrics/mAP50-95(M)")}


ONE2MANY = "one-to-many "  # prefix of the curves of a YOLO26 harvest run's one-to-many head (val_o2m_* columns)
# which head each tool validates, predicts and exports a YOLO26 model with by default
DEFAULT_HEAD = {"harvest": "one2one", "ultralytics": "one2many"}
HEAD_NAMES = {"one2one": "one-to-one head, top-k", "one2many": "one-to-many head + NMS"}


def read_curves(path: Path, tool: str) -> dict[str, list[float]]:
    """Per-epoch all-class validation of one run: the four metrics and ``fitness`` = Σ over box and mask of
    0.1·mAP50 + 0.9·mAP50-95 (the definition both tools select best.pt by), computed the same way for both."""
    column = 0 if tool == "harvest" else 1
    with open(path, newline="") as fh:
        rows = [{k.strip(): v for k, v in row.items()} for row in csv.DictReader(fh)]
    curves = {name: [float(row[cols[column]]) for row in rows] for name, cols in CURVE_COLUMNS.items()}
    curves["fitness"] = [0.1 * bm + 0.9 * b + 0.1 * mm + 0.9 * m for bm, b, mm, m in
                         zip(curves["box mAP50"], curves["box mAP50-95"], curves["mask mAP50"], curves["mask mAP50-95"])]
    if tool == "harvest" and rows and "val_strawberry_box_mAP50_95" in rows[0]:
        curves["strawberry box mAP50-95"] = [float(row["val_strawberry_box_mAP50_95"]) for row in rows]
    if tool == "harvest" and rows and "val_o2m_fitness" in rows[0]:  # YOLO26 with val.one_to_many
        o2m = {name: [float(row[cols[0].replace("val_", "val_o2m_", 1)]) for row in rows]
               for name, cols in CURVE_COLUMNS.items()}
        curves[ONE2MANY + "fitness"] = [0.1 * bm + 0.9 * b + 0.1 * mm + 0.9 * m for bm, b, mm, m in
                                        zip(o2m["box mAP50"], o2m["box mAP50-95"], o2m["mask mAP50"],
                                            o2m["mask mAP50-95"])]
        curves[ONE2MANY + "box mAP50-95"] = o2m["box mAP50-95"]
        if "val_o2m_strawberry_box_mAP50_95" in rows[0]:
            curves[ONE2MANY + "strawberry box mAP50-95"] = [float(row["val_o2m_strawberry_box_mAP50_95"]) for row in rows]
    return curves


def warmup_epochs(epochs: int, warmup: float = 3.0) -> int:
    """Epochs in warm-up: ``min(warmup, epochs - 1)`` rounded up (both trainers' rule)."""
    return int(math.ceil(min(warmup, max(epochs - 1, 0))))


def largest_drop(curve: list[float], after: int) -> dict:
    """The largest relative fall of the curve from one epoch to the next, for transitions that end after
    epoch ``after`` (1-based): ``{"drop": (prev - cur) / prev, "epoch": cur's epoch}``."""
    worst = {"drop": 0.0, "epoch": None}
    for k in range(max(after, 1), len(curve)):
        prev, cur = curve[k - 1], curve[k]
        if prev > 0 and (prev - cur) / prev > worst["drop"]:
            worst = {"drop": (prev - cur) / prev, "epoch": k + 1}
    return worst


def curves_of(work: Path, name: str, seeds: list[int]) -> dict[int, dict[str, list[float]]]:
    tool = cmp.CONFIGS[name].tool
    return {seed: read_curves(cmp.run_dir(work, name, seed) / "train" / "results.csv", tool) for seed in seeds}


def same_toolkit_code(commits: list[str]) -> bool:
    """Whether ``harvest/`` is identical in every commit (the trainings may span commits of benchmarks or docs)."""
    return all(subprocess.run(["git", "diff", "--quiet", commits[0], other, "--", "harvest"], cwd=REPO).returncode == 0
               for other in commits[1:])


def ultralytics_version(args) -> str:
    python = Path(args.ulvenv) / "bin" / "python"
    out = subprocess.run([str(python), "-c", "import ultralytics; print(ultralytics.__version__)"],
                         capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def training_shas(work: Path, names: list[str], seeds: list[int]) -> list[str]:
    """The git commits recorded by the harvest training runs (their args.yaml): the code that trained."""
    import yaml

    shas = set()
    for name in names:
        for seed in seeds:
            args = cmp.run_dir(work, name, seed) / "train" / "args.yaml"
            if cmp.CONFIGS[name].tool == "harvest" and args.is_file():
                shas.add(str(yaml.safe_load(args.read_text()).get("git_sha")))
    return sorted(shas)


def plot_curves(curves: dict[str, dict[int, list[float]]], path: Path, setup: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = []  # (title, [(configuration, colour)]): a family's pair, or (--configs) the runs given
    for family in PAIRS:
        if all(n in curves for n in PAIRS[family]):
            shown = list(zip(PAIRS[family], ("tab:red", "tab:blue")))
            if ONE2MANY + PAIRS[family][0] in curves:
                shown.append((ONE2MANY + PAIRS[family][0], "tab:orange"))
            if family == "yolo11" and ABLATION in curves:
                shown.append((ABLATION, "0.55"))
            columns.append((family, shown))
    if not columns:
        columns.append(("runs", list(zip(curves, ("tab:red", "tab:blue", "0.55", "tab:green")))))
    metrics = (("fitness", "val fitness (box + mask)"), ("box mAP50-95", "val box mAP50-95 (all classes)"))
    fig, axes = plt.subplots(len(metrics), len(columns), figsize=(6.5 * len(columns), 4 * len(metrics)),
                             squeeze=False)
    for col, (family, shown) in enumerate(columns):
        for row, (metric, label) in enumerate(metrics):
            ax = axes[row][col]
            for name, colour in shown:
                for k, (seed, logged) in enumerate(sorted(curves[name].items())):
                    curve = logged[metric]
                    ax.plot(range(1, len(curve) + 1), curve, color=colour, alpha=0.85, marker="o", markersize=3,
                            linestyle=("-", "--", ":", "-.")[k % 4], label=f"{name} seed {seed}")
            ax.axvspan(0.5, warmup_epochs(setup["epochs"]) + 0.5, color="0.9", zorder=0, label="warm-up")
            ax.set_title(f"{family}: {label}, each tool's own validator", fontsize=10)
            ax.set_xlabel("epoch")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"real photos: {setup['images']['train']} train / {setup['images']['val']} val images "
                 f"(split by source photo), imgsz {setup['imgsz']}, batch {setup['batch']}, {setup['epochs']} epochs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def strawberry(result: dict, kind: str):
    return (result["measured"].get("strawberry", {}).get(kind) or {}).get("mAP50_95")


def summarise(results: list[dict], curves: dict, setup: dict) -> dict:
    by_name: dict[str, list[dict]] = {}
    for r in results:
        by_name.setdefault(r["config"], []).append(r)
    configs = {}
    after = warmup_epochs(setup["epochs"])
    for name, runs in by_name.items():
        entry = {"seeds": [r["seed"] for r in runs]}
        for kind in ("box", "mask"):
            values = [strawberry(r, kind) for r in runs]
            entry[f"strawberry {kind} mAP50-95"] = dict(zip(("mean", "sd"), cmp.mean_sd(values)), values=values)
            values = [cmp.figure(r, (kind, "mAP50_95")) for r in runs]
            entry[f"all {kind} mAP50-95"] = dict(zip(("mean", "sd"), cmp.mean_sd(values)), values=values)
        for metric in ("fitness", "box mAP50-95"):
            drops = {seed: largest_drop(logged[metric], after) for seed, logged in curves[name].items()}
            entry[f"largest post-warm-up drop, {metric}"] = {"max": max(d["drop"] for d in drops.values()),
                                                             "per_seed": {str(s): d for s, d in drops.items()}}
        entry["curves"] = {str(s): c for s, c in curves[name].items()}
        entry["train s"] = dict(zip(("mean", "sd"), cmp.mean_sd([r["train_seconds"] for r in runs])))
        entry["optimizer steps"] = [r["optimizer_steps"] for r in runs]
        configs[name] = entry
    for name, runs in by_name.items():
        if all("heads" in r for r in runs):
            configs[name]["heads"] = heads_entry(runs, curves[name], after, cmp.CONFIGS[name].tool)
    gaps = {}
    for family, (ours, theirs) in PAIRS.items():
        if ours in configs and theirs in configs:
            gaps[family] = {key: configs[ours][key]["mean"] - configs[theirs][key]["mean"]
                            for key in ("strawberry box mAP50-95", "strawberry mask mAP50-95")}
            gaps[family]["sd excess box"] = configs[ours]["strawberry box mAP50-95"]["sd"] - \
                configs[theirs]["strawberry box mAP50-95"]["sd"]
            gaps[family]["sd excess mask"] = configs[ours]["strawberry mask mAP50-95"]["sd"] - \
                configs[theirs]["strawberry mask mAP50-95"]["sd"]
        if ours in configs and theirs in configs and "heads" in configs[ours] and "heads" in configs[theirs]:
            gaps[family]["by head"] = {
                head: {key: configs[ours]["heads"][head][key][stat] - configs[theirs]["heads"][head][key][stat]
                       for key in ("strawberry box mAP50-95", "strawberry mask mAP50-95") for stat in ("mean",)}
                | {f"sd excess {kind}": configs[ours]["heads"][head][f"strawberry {kind} mAP50-95"]["sd"]
                   - configs[theirs]["heads"][head][f"strawberry {kind} mAP50-95"]["sd"] for kind in ("box", "mask")}
                for head in HEAD_NAMES}
    return {"setup": setup, "configs": configs, "gaps": gaps}


def heads_entry(runs: list[dict], curves: dict, after: int, tool: str) -> dict:
    """Per head of a YOLO26 configuration: strawberry box / mask mAP50-95 (mean ± SD) and, where the head's
    per-epoch validation was logged, its largest post-warm-up drop (ultralytics logs its default head only)."""
    heads = {}
    for head in HEAD_NAMES:
        entry = {}
        for kind in ("box", "mask"):
            values = [((r["heads"][head].get("strawberry", {}).get(kind)) or {}).get("mAP50_95") for r in runs]
            entry[f"strawberry {kind} mAP50-95"] = dict(zip(("mean", "sd"), cmp.mean_sd(values)), values=values)
        prefix = "" if head == DEFAULT_HEAD[tool] else ONE2MANY if tool == "harvest" else None
        for metric in ("fitness", "box mAP50-95", "strawberry box mAP50-95"):
            logged = {seed: c.get(prefix + metric) for seed, c in curves.items()} if prefix is not None else {}
            if logged and all(logged.values()):
                drops = {seed: largest_drop(c, after) for seed, c in logged.items()}
                entry[f"largest post-warm-up drop, {metric}"] = {
                    "max": max(d["drop"] for d in drops.values()), "per_seed": {str(k): d for k, d in drops.items()}}
        heads[head] = entry
    return heads


def report_markdown(summary: dict) -> str:
    setup = summary["setup"]
    pm = cmp.pm
    lines = [f"Real photos: `data/real/strawberry_coco_1` (Roboflow export, MIT), {setup['versions']} exported "
             f"version(s) of each source photo; imported by `harvest data coco --val-fraction {setup['val_fraction']} "
             f"--seed {setup['split_seed']}`, split **by source photo**: {setup['images']['train']} train / "
             f"{setup['images']['val']} val images ({setup['source_photos']['train']} / "
             f"{setup['source_photos']['val']} source photos, none on both sides). Inputs (the same for every row): "
             f"imgsz {setup['imgsz']}, batch {setup['batch']}, {setup['epochs']} epochs, a step per batch (ultralytics "
             f"nbs = batch), CPU, {setup['threads']} thread(s) per training, {setup['jobs']} trainings at a time, "
             f"training seeds {', '.join(str(s) for s in setup['seeds'])}; every optimizer, schedule and "
             "augmentation setting each tool's default. Computed: every figure below. Scoring: the toolkit's "
             "evaluator on the whole val split, conf 0.001, IoU 0.7, single-label NMS, 300 detections (YOLO26: each "
             "tool's default head, harvest's one-to-one top-k and ultralytics' one-to-many + NMS — both heads "
             "below); mean ± sample SD over the seeds. "
             f"Trained from commit(s) {', '.join(c[:10] for c in setup['training_commits'])} (the harvest runs' "
             f"args.yaml{'; harvest/ is identical in all of them' if setup.get('same_toolkit_code') else ''}) "
             f"against ultralytics {setup['ultralytics_version']}.",
             "",
             "| configuration | seeds | strawberry box mAP50-95 | strawberry mask mAP50-95 | all-class box | "
             "all-class mask | largest post-warm-up drop: val fitness | same: val box mAP50-95 | train s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, e in summary["configs"].items():
        lines.append(f"| {name} | {len(e['seeds'])} | {pm(e['strawberry box mAP50-95'])} | "
                     f"{pm(e['strawberry mask mAP50-95'])} | {pm(e['all box mAP50-95'])} | "
                     f"{pm(e['all mask mAP50-95'])} | {100 * e['largest post-warm-up drop, fitness']['max']:.0f} % | "
                     f"{100 * e['largest post-warm-up drop, box mAP50-95']['max']:.0f} % | "
                     f"{pm(e['train s'], 0)} |")
    if setup.get("not_run"):
        lines += ["", "Not run (out of time in the session that trained these): " + "; ".join(setup["not_run"]) + "."]
    lines += ["", "Gaps (harvest − ultralytics, means over the seeds; SD excess = harvest's SD − ultralytics'):", ""]
    for family, gap in summary["gaps"].items():
        lines.append(f"- {family}: strawberry box {gap['strawberry box mAP50-95']:+.3f}, mask "
                     f"{gap['strawberry mask mAP50-95']:+.3f}; SD excess box {gap['sd excess box']:+.3f}, mask "
                     f"{gap['sd excess mask']:+.3f}")
    by_head = [(name, e) for name, e in summary["configs"].items() if "heads" in e]
    if by_head:
        lines += ["", "**YOLO26 family, each head scored** (the same checkpoints; the toolkit's evaluator, "
                  "single-label NMS IoU 0.7 for the one-to-many head). The tools differ in the head they use by "
                  "default: harvest (the paper) the one-to-one head's top-k; ultralytics 8.4 the one-to-many head "
                  "with NMS (`nms=None`; `nms=False` selects the one-to-one head). The first table's YOLO26 rows are "
                  "each tool's default; like for like is the same head on both sides:", "",
                  "| configuration | head | default? | strawberry box mAP50-95 | strawberry mask mAP50-95 | "
                  "largest post-warm-up drop: val fitness | same: val box mAP50-95 | same: val strawberry box "
                  "mAP50-95 |", "|---|---|---|---|---|---|---|---|"]
        for name, e in by_head:
            tool = cmp.CONFIGS[name].tool
            for head, label in HEAD_NAMES.items():
                h = e["heads"][head]
                drop = {m: (f"{100 * h[f'largest post-warm-up drop, {m}']['max']:.0f} %"
                            if f"largest post-warm-up drop, {m}" in h else "not logged")
                        for m in ("fitness", "box mAP50-95", "strawberry box mAP50-95")}
                lines.append(f"| {name} | {label} | {'yes' if DEFAULT_HEAD[tool] == head else 'no'} | "
                             f"{pm(h['strawberry box mAP50-95'])} | {pm(h['strawberry mask mAP50-95'])} | "
                             f"{drop['fitness']} | {drop['box mAP50-95']} | {drop['strawberry box mAP50-95']} |")
        lines += ["", "Gaps by head (harvest − ultralytics, same head):", ""]
        for family, gap in summary["gaps"].items():
            for head, g in gap.get("by head", {}).items():
                lines.append(f"- {family}, {HEAD_NAMES[head]}: strawberry box {g['strawberry box mAP50-95']:+.3f}, "
                             f"mask {g['strawberry mask mAP50-95']:+.3f}; SD excess box {g['sd excess box']:+.3f}, "
                             f"mask {g['sd excess mask']:+.3f}")
    lines += ["", f"The val curves (`real_data.png`) are each tool's own per-epoch validation of its EMA weights "
              f"(harvest: its validator on the {setup['images']['val']} val images, multi-label NMS, YOLO26's one-to-one "
              "head and, orange, its one-to-many head where logged (`val.one_to_many`); ultralytics: its validator, "
              "which scores YOLO26's one-to-many head), all classes; fitness = Σ over box and mask of 0.1·mAP50 + 0.9·mAP50-95, computed the same "
              "way from both tools' logs. A drop is (previous − current) / previous over the epoch-to-epoch transitions "
              f"after the warm-up's {warmup_epochs(setup['epochs'])} epochs; the column gives the largest over all "
              "seeds. The val split holds few hand instances (a real export's 'people' class), so the all-class "
              "curves of both tools swing with that class; harvest's results.csv also logs each class's curve (the "
              "by-head table's last column; ultralytics logs no per-class curve).",
              "Not matched: each tool's augmentation pipeline, its loss code and its validator (the table's "
              "scores all come from one evaluator)."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/real_data", help="folder for data, runs and logs")
    parser.add_argument("--source", default=str(SOURCE), help="the Roboflow COCO export folder")
    parser.add_argument("--versions", type=int, default=1, help="exported versions of each source photo to use")
    parser.add_argument("--val-fraction", type=float, default=0.2)
    parser.add_argument("--split-seed", type=int, default=0)
    parser.add_argument("--imgsz", type=int, default=256)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--family", default="yolo11,yolo26", help="comma separated subset of yolo11, yolo26")
    parser.add_argument("--ablation", action="store_true", help=f"also train '{ABLATION}' (harvest's schedule "
                                                                 "before the fix) for every seed")
    parser.add_argument("--configs", default=None, help="comma separated configuration names to run instead of "
                                                         f"--family/--ablation's (e.g. '{FLOOR}')")
    parser.add_argument("--name", default="real_data", help="artifact name under --results")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--ulvenv", default="/work/ulvenv")
    parser.add_argument("--set", action="append", default=[], help="extra key=value for every harvest training")
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--note", action="append", default=[], help="a line added to the report (how runs were made)")
    parser.add_argument("--results", default=None, help="folder for real_data.{json,md,png} (docs/results)")
    parser.add_argument("--allow-dirty", action="store_true", help="write --results from uncommitted code (marked)")
    parser.add_argument("--report-only", action="store_true", help="train nothing: report the runs already scored "
                                                                    "in --work (the training commits are recorded)")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    names = [n for f in args.family.split(",") if f for n in PAIRS[f]] + ([ABLATION] if args.ablation else [])
    if args.configs:
        names = [n.strip() for n in args.configs.split(",") if n.strip()]
        unknown = [n for n in names if n not in cmp.CONFIGS]
        if unknown:
            raise SystemExit(f"error: unknown --configs {unknown}; known: {sorted(cmp.CONFIGS)}")
    if args.results and not args.allow_dirty:
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "harvest", "benchmarks"], cwd=REPO,
                               capture_output=True, text=True).stdout.strip()
        if dirty:
            raise SystemExit("error: the toolkit or benchmarks have uncommitted changes; commit them first (an "
                             "artifact must name the code that wrote it) or pass --allow-dirty")
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    missing: list[str] = []
    if args.report_only:  # the runs scored in --work; a (configuration, seed) never scored is named, not guessed
        split = split_counts(work / "fault")
        results = []
        for seed in seeds:
            for name in names:
                score = cmp.run_dir(work, name, seed) / "score.json"
                if score.is_file():  # a YOLO26 run's other head is scored here if it never was
                    results.append(cmp.score_heads(work, name, seed, args, json.loads(score.read_text())))
                else:
                    missing.append(f"{name} seed {seed}")
    else:
        split = make_data(work, args)
        results = cmp.run_matrix(work, names, seeds, args)
    scored = {(r["config"], r["seed"]) for r in results}
    curves = {name: curves_of(work, name, [s for s in seeds if (name, s) in scored]) for name in names}
    plotted = dict(curves)  # a YOLO26 harvest run's one-to-many head, where logged, as a curve of its own
    for name in names:
        logged = curves[name]
        if logged and all(ONE2MANY + "fitness" in c for c in logged.values()):
            plotted[ONE2MANY + name] = {seed: {m: c[ONE2MANY + m] for m in ("fitness", "box mAP50-95")}
                                        for seed, c in logged.items()}
    setup = {k: getattr(args, k) for k in ("versions", "val_fraction", "split_seed", "imgsz", "epochs", "batch",
                                            "threads", "jobs")}
    setup.update(split, seeds=seeds, configs=names, harvest_overrides=list(args.set),
                 training_commits=training_shas(work, names, seeds), ultralytics_version=ultralytics_version(args),
                 not_run=missing)
    setup["same_toolkit_code"] = same_toolkit_code(setup["training_commits"])
    summary = summarise(results, curves, setup)
    summary["notes"] = list(args.note)
    markdown = report_markdown(summary) + "".join(f"\n\nNote: {line}" for line in args.note)
    print(markdown)
    if args.results:
        from common import write_result

        out = Path(args.results)
        out.mkdir(parents=True, exist_ok=True)
        plot_curves(plotted, out / f"{args.name}.png", setup)
        write_result(out, args.name, summary, markdown + f"\n\n![val curves]({args.name}.png)", threads=args.threads,
                     allow_dirty=args.allow_dirty)
        print(f"wrote {out / args.name}.md, .json and .png")


if __name__ == "__main__":
    main()
