"""Does SRR-Net learn as well as the reference? SRR-Net-n against ultralytics YOLO11n-seg (and YOLO26).

A matrix of configurations × training seeds on ONE synthetic FaultData set, every run trained from
scratch on the CPU with the same images, split, epochs, batch, image size and seed, and every run
scored by the SAME evaluator with the SAME post-processing (conf 0.001, IoU 0.7, single-label NMS,
300 detections): ``harvest eval srrnet --single-label`` for harvest's ``best.pt``, ``harvest eval
detections`` for a COCO results file of ultralytics' ``best.pt`` predictions on the val split.
Ultralytics' own validator's figures are kept beside. YOLO26 models have two heads and the tools'
defaults differ — harvest predicts with the one-to-one head's top-k (the paper), ultralytics 8.4 with
the one-to-many head and NMS (``nms=None``) — so :func:`score_heads` scores every YOLO26 run with
both (``score.json``'s ``heads``); ``measured`` is each tool's default.

Configurations (``CONFIGS``): harvest with its default step per batch and with ``train.nbs=64``
(gradient accumulation to ultralytics' nominal batch), ultralytics with its default ``nbs 64``
and with ``nbs`` equal to the batch (a step per batch); ``seg`` against YOLO11n-seg, and ``srr``.
The report gives mean ± sample SD over the seeds of box/mask mAP50-95 and mAP50, ripeness MAE,
the optimizer steps each run took (counted: harvest's checkpoint, a wrapper on ultralytics'
``optimizer_step``) and the training time, then paired (same-seed) differences for each
comparison in ``COMPARISONS``.

Ultralytics is never imported by the toolkit: it lives in its own venv (``--ulvenv``), where
``_ultralytics_side.py`` trains and predicts with only the standard library, numpy and ultralytics
imported. YOLO models are built from their YAML (no pretrained
weights); everything in ultralytics that downloads is off (``YOLO_OFFLINE=1``, settings sync off,
``plots=False``). Its labels are a converted copy with the ripeness column stripped; the images
are hard links to the same files.

    python benchmarks/compare_ultralytics.py --work /tmp/cmp --family yolo11 --seeds 0,1,2 \
        --train 120 --val 40 --size 160 --imgsz 160 --epochs 20 --jobs 2 --results docs/results

Runs already scored in ``--work`` are reused (``--force`` retrains), so an interrupted matrix
continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _ultralytics_side import OFFLINE_ENV  # noqa: E402  (stdlib-only at import)

HERE = Path(__file__).resolve()
REPO = HERE.parent.parent
SIDE = HERE.parent / "_ultralytics_side.py"  # what runs in the ultralytics venv
STAGES = ("data", "srrnet", "ultralytics", "score")
METRICS = ("P", "R", "mAP50", "mAP50_95")


# ---------------------------------------------------------------------------------------------
# toolkit side: data, the runs of every configuration and seed, scoring, the aggregated report
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Config:
    """One trained configuration. ``tool``: harvest | ultralytics; ``model``: the harvest arch or the
    ultralytics YAML; ``nbs``: nominal batch (None: harvest's step per batch; "batch": equal to the
    batch, i.e. ultralytics without accumulation); ``sets``: extra harvest ``--set`` key=value items."""

    tool: str
    model: str
    variant: str = "seg"
    nbs: object = None
    sets: tuple[str, ...] = ()


CONFIGS = {
    "srrnet-n seg": Config("harvest", "yolo11", "seg"),
    "srrnet-n srr": Config("harvest", "yolo11", "srr"),
    "srrnet-n seg nbs64": Config("harvest", "yolo11", "seg", 64),
    "yolo11n-seg": Config("ultralytics", "yolo11n-seg.yaml", nbs=64),
    "yolo11n-seg nbs=batch": Config("ultralytics", "yolo11n-seg.yaml", nbs="batch"),
    "srrnet26-n seg": Config("harvest", "yolo26", "seg"),
    "srrnet26-n srr": Config("harvest", "yolo26", "srr"),
    "srrnet26-n srr progloss ripeness": Config("harvest", "yolo26", "srr", sets=("loss.ripeness_weighting=progloss",)),
    "yolo26n-seg": Config("ultralytics", "yolo26n-seg.yaml", nbs=64),
    "yolo26n-seg nbs=batch": Config("ultralytics", "yolo26n-seg.yaml", nbs="batch"),
}
FAMILIES = {"yolo11": ["srrnet-n seg", "srrnet-n srr", "srrnet-n seg nbs64", "yolo11n-seg", "yolo11n-seg nbs=batch"],
            "yolo26": ["srrnet26-n seg", "srrnet26-n srr", "srrnet26-n srr progloss ripeness", "srrnet-n srr",
                       "yolo26n-seg nbs=batch"]}
# (title, config a, config b): the comparisons the report states, a − b paired by seed
COMPARISONS = [
    ("defaults vs defaults (harvest steps every batch; ultralytics accumulates to nbs 64)",
     "srrnet-n seg", "yolo11n-seg"),
    ("matched steps, a step per batch (ultralytics nbs = batch)", "srrnet-n seg", "yolo11n-seg nbs=batch"),
    ("matched steps, nominal batch 64 (harvest train.nbs=64)", "srrnet-n seg nbs64", "yolo11n-seg"),
    ("srr (with the ripeness branch) vs YOLO11n-seg, defaults", "srrnet-n srr", "yolo11n-seg"),
    ("YOLO26 family, matched steps (a step per batch)", "srrnet26-n seg", "yolo26n-seg nbs=batch"),
    ("ripeness branch, YOLO26 vs YOLO11 family (both harvest, same steps)", "srrnet26-n srr", "srrnet-n srr"),
    ("YOLO26 ripeness weighting, constant (default) vs ProgLoss", "srrnet26-n srr", "srrnet26-n srr progloss ripeness"),
]


def slug(name: str) -> str:
    return name.replace(" ", "_").replace("=", "-")


def run_dir(work: Path, name: str, seed: int) -> Path:
    return work / "runs" / slug(name) / f"seed{seed}"


def harvest_cli() -> str:
    """The ``harvest`` entry point of the interpreter running this script."""
    exe = Path(sys.executable).parent / "harvest"
    if not exe.exists():
        raise SystemExit(f"error: {exe} not found; run this script with the toolkit's venv (.venv/bin/python)")
    return str(exe)


def run_logged(command: list[str], log: Path, env: dict | None = None, done=None) -> float:
    """Run ``command`` with stdout+stderr to ``log``; returns its wall time in seconds, exits on failure.

    ``done``: optional callable; when the command fails but ``done()`` is true (its results are all
    on disk, e.g. every epoch trained and only the closing evaluation broke), warn and go on.
    """
    print(f"$ {' '.join(command)}  > {log}", flush=True)
    start = time.perf_counter()
    with open(log, "w") as handle:
        code = subprocess.call(command, stdout=handle, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    seconds = time.perf_counter() - start
    if code != 0 and done is not None and done():
        print(f"warning: status {code}, but its results are complete; going on (see {log})", file=sys.stderr)
        return seconds
    if code != 0:
        tail = log.read_text(errors="replace").splitlines()[-15:]
        raise SystemExit(f"error: command failed with status {code} (see {log}):\n" + "\n".join(tail))
    return seconds


def make_data(work: Path, args) -> None:
    """Synthetic FaultData, and its ultralytics copy: hard-linked images, labels without ripeness."""
    data = work / "fault"
    if data.exists():
        shutil.rmtree(data)
    run_logged([harvest_cli(), "data", "synth", "fault", "--out", str(data), "--train", str(args.train),
                "--val", str(args.val), "--size", args.size, "--seed", str(args.data_seed)], work / "synth.log")
    strip_ripeness(data, work / "fault_ul")


def strip_ripeness(src: Path, dst: Path) -> None:
    """Copy a FaultData folder for ultralytics: images hard-linked, label rows ``<cls> <polygon>``.

    A FaultData row is ``<cls> <ripeness> <x1> <y1> …`` (an odd count of values after cls); a row
    already without ripeness (even count) is copied as it is.
    """
    if dst.exists():
        shutil.rmtree(dst)
    for split in ("train", "val"):
        (dst / "images" / split).mkdir(parents=True)
        (dst / "labels" / split).mkdir(parents=True)
        for image in sorted((src / "images" / split).iterdir()):
            try:
                os.link(image, dst / "images" / split / image.name)
            except OSError:  # another file system: a copy holds the same bytes
                shutil.copy2(image, dst / "images" / split / image.name)
        for label in sorted((src / "labels" / split).glob("*.txt")):
            rows = []
            for line in label.read_text().splitlines():
                values = line.split()
                if not values:
                    continue
                if (len(values) - 1) % 2 == 1:
                    values = [values[0]] + values[2:]
                rows.append(" ".join(values))
            (dst / "labels" / split / label.name).write_text("\n".join(rows) + ("\n" if rows else ""))
    names = read_names(src / "data.yaml")
    lines = [f"path: {dst.resolve()}", "train: images/train", "val: images/val", "names:"]
    lines += [f"  {i}: {name}" for i, name in enumerate(names)]
    (dst / "data.yaml").write_text("\n".join(lines) + "\n")


def read_names(yaml_path: Path) -> list[str]:
    import yaml

    names = yaml.safe_load(yaml_path.read_text())["names"]
    return [names[k] for k in sorted(names)] if isinstance(names, dict) else list(names)


def thread_env(threads: int) -> dict:
    env = dict(os.environ)
    env.update({"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads), "CI": "true"})
    return env


def epochs_done(results_csv: Path) -> int:
    """Rows (epochs) in a run's ``results.csv``; 0 when there is none."""
    if not results_csv.exists():
        return 0
    return max(0, len([line for line in results_csv.read_text().splitlines() if line.strip()]) - 1)


def train_and_score(work: Path, name: str, seed: int, args) -> dict:
    """Train configuration ``name`` with ``seed``, score it with the toolkit's evaluator, write score.json."""
    cfg, folder = CONFIGS[name], run_dir(work, name, seed)
    if (folder / "score.json").exists() and not args.force:
        return score_heads(work, name, seed, args, json.loads((folder / "score.json").read_text()))
    train = folder / "train"
    # a finished harvest training (e.g. one whose scoring was interrupted) is scored, not retrained
    trained = (cfg.tool == "harvest" and not args.force and epochs_done(train / "results.csv") == args.epochs
               and (train / "weights" / "best.pt").exists())
    if folder.exists() and not trained:
        shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    env = thread_env(args.threads)
    if cfg.tool == "harvest":
        options = ["--set", f"model.arch={cfg.model}"] + (["--set", f"train.nbs={cfg.nbs}"] if cfg.nbs else []) \
            + [item for pair in cfg.sets for item in ("--set", pair)]
        seconds = recorded_seconds(folder, train) if trained else run_logged([harvest_cli(), "train", "srrnet", "--data", str(work / "fault"), "--model", "n",
                              "--variant", cfg.variant, "--epochs", str(args.epochs), "--imgsz", str(args.imgsz),
                              "--batch", str(args.batch), "--seed", str(seed), "--device", "cpu", "--out", str(train),
                              *options, *[f"--set={item}" for item in args.set]], folder / "train.log", env=env,
                             done=lambda: epochs_done(train / "results.csv") == args.epochs
                             and (train / "weights" / "best.pt").exists())
        (folder / "train_time.json").write_text(json.dumps({"train_seconds": round(seconds, 1)}))
        scored = folder / "eval.json"
        run_logged([harvest_cli(), "eval", "srrnet", "--weights", str(train / "weights" / "best.pt"), "--data",
                    str(work / "fault"), "--single-label", "--device", "cpu", "--out", str(scored)],
                   folder / "eval.log", env=env)
        result = {"train_seconds": round(seconds, 1), "optimizer_steps": harvest_steps(train / "weights" / "last.pt"),
                  "measured": load_payload(scored), "curve": str(train / "results.csv")}
    else:
        python, env = ultralytics_side(folder, args)
        nbs = args.batch if cfg.nbs == "batch" else int(cfg.nbs)
        run_logged([str(python), str(SIDE), "--data", str(work / "fault_ul" / "data.yaml"),
                    "--project", str(folder), "--epochs", str(args.epochs), "--imgsz", str(args.imgsz),
                    "--batch", str(args.batch), "--seed", str(seed), "--threads", str(args.threads),
                    "--model-yaml", cfg.model, "--nbs", str(nbs)], folder / "train.log", env=env)
        report = json.loads((folder / "ultralytics_report.json").read_text())
        scored = folder / "eval.json"
        run_logged([harvest_cli(), "eval", "detections", report["predictions"], "--data", str(work / "fault"),
                    "--out", str(scored)], folder / "eval.log", env=thread_env(args.threads))
        result = {"train_seconds": report["train_seconds"], "optimizer_steps": report["optimizer_steps"],
                  "measured": load_payload(scored), "ultralytics_own_val": report["ultralytics_own_val"],
                  "curve": str(folder / "train" / "results.csv")}
    result.update({"config": name, "seed": seed})
    (folder / "score.json").write_text(json.dumps(result, indent=2))
    return score_heads(work, name, seed, args, result)


def ultralytics_side(folder: Path, args) -> tuple[Path, dict]:
    """The ultralytics venv's interpreter and the environment ``_ultralytics_side.py`` runs in for the
    run ``folder``: the thread count, offline, and a private settings file (nothing shared is changed)."""
    python = Path(args.ulvenv) / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"error: {python} not found; create the ultralytics venv or pass --ulvenv")
    env = thread_env(args.threads)
    env.update(OFFLINE_ENV)
    env["YOLO_CONFIG_DIR"] = str(folder / "settings")
    return python, env


def end_to_end(cfg: Config) -> bool:
    """Whether the configuration trains a YOLO26 (two-head, end-to-end) model."""
    return cfg.model == "yolo26" if cfg.tool == "harvest" else Path(cfg.model).name.startswith("yolo26")


def score_heads(work: Path, name: str, seed: int, args, result: dict) -> dict:
    """A YOLO26 run scored with **both** of its heads by the toolkit's evaluator: ``result["heads"] =
    {"one2one": …, "one2many": …}`` (written back to score.json; scores nothing twice).

    The tools differ in which head they use by default: harvest (the paper) predicts with the one-to-one
    head's top-k; ultralytics 8.4 with the one-to-many head and NMS (``nms=None``; ``nms=False`` selects
    the one-to-one head). ``result["measured"]`` stays each tool's default; the heads make the
    like-for-like comparison. Other configurations are returned unchanged.
    """
    cfg, folder = CONFIGS[name], run_dir(work, name, seed)
    if not end_to_end(cfg) or "heads" in result:
        return result
    env = thread_env(args.threads)
    if cfg.tool == "harvest":
        scored = folder / "eval_one2many.json"
        run_logged([harvest_cli(), "eval", "srrnet", "--weights", str(folder / "train" / "weights" / "best.pt"),
                    "--data", str(work / "fault"), "--single-label", "--nms", "--device", "cpu", "--out", str(scored)],
                   folder / "eval_one2many.log", env=env)
        result["heads"] = {"one2one": result["measured"], "one2many": load_payload(scored)}
    else:
        python, env = ultralytics_side(folder, args)
        log = folder / "predict_one2one.log"
        run_logged([str(python), str(SIDE), "--predict-one2one", str(folder / "train" / "weights" / "best.pt"),
                    "--data", str(work / "fault_ul" / "data.yaml"), "--project", str(folder), "--imgsz",
                    str(args.imgsz), "--threads", str(args.threads)], log, env=env)
        predictions = folder / "ultralytics_val_predictions_one2one.json"
        scored = folder / "eval_one2one.json"
        run_logged([harvest_cli(), "eval", "detections", str(predictions), "--data", str(work / "fault"),
                    "--out", str(scored)], folder / "eval_one2one.log", env=thread_env(args.threads))
        result["heads"] = {"one2one": load_payload(scored), "one2many": result["measured"]}
    (folder / "score.json").write_text(json.dumps(result, indent=2))
    return result


def recorded_seconds(folder: Path, train: Path) -> float:
    """Training wall time of a finished run: as timed by this script, else the sum of its epoch times."""
    if (folder / "train_time.json").exists():
        return json.loads((folder / "train_time.json").read_text())["train_seconds"]
    import csv

    with open(train / "results.csv", newline="") as fh:
        return round(sum(float(row["time_s"]) for row in csv.DictReader(fh)), 1)


def harvest_steps(last_pt: Path) -> int:
    """Optimizer steps of a harvest run, read from its last checkpoint (the count the loop kept)."""
    code = ("import sys, torch; print(torch.load(sys.argv[1], map_location='cpu', weights_only=True)['step'])")
    out = subprocess.run([sys.executable, "-c", code, str(last_pt)], capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


def load_payload(path: Path) -> dict:
    """The per-class metrics of an ``--out FILE.json`` table (``{class: {box, mask, ripeness_MAE}}``)."""
    payload = json.loads(path.read_text())
    for key in ("measured", "data", "results"):
        if isinstance(payload, dict) and key in payload and isinstance(payload[key], dict):
            payload = payload[key]
    return payload


def run_matrix(work: Path, names: list[str], seeds: list[int], args) -> list[dict]:
    """Every (configuration, seed), ``args.jobs`` at a time (each its own process tree)."""
    from concurrent.futures import ThreadPoolExecutor

    jobs = [(name, seed) for seed in seeds for name in names]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        return list(pool.map(lambda job: train_and_score(work, job[0], job[1], args), jobs))


# ---------------------------------------------------------------------------------------------
# aggregation: mean ± SD over seeds, paired differences
# ---------------------------------------------------------------------------------------------

FIGURES = (("box mAP50-95", ("box", "mAP50_95")), ("box mAP50", ("box", "mAP50")),
           ("mask mAP50-95", ("mask", "mAP50_95")), ("mask mAP50", ("mask", "mAP50")))


def figure(result: dict, path: tuple[str, str]):
    node = result["measured"].get("all", {}).get(path[0]) or {}
    return node.get(path[1])


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample SD (ddof 1; 0 for a single value)."""
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not values:
        return float("nan"), float("nan")
    mean = sum(values) / len(values)
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else 0.0
    return mean, sd


def aggregate(results: list[dict]) -> dict:
    """Per configuration: mean/SD over seeds of every figure, ripeness MAE, steps, train time."""
    by_config: dict[str, list[dict]] = {}
    for r in results:
        by_config.setdefault(r["config"], []).append(r)
    out = {}
    for name, runs in by_config.items():
        entry = {"seeds": [r["seed"] for r in runs]}
        for label, path in FIGURES:
            entry[label] = dict(zip(("mean", "sd"), mean_sd([figure(r, path) for r in runs])),
                                values=[figure(r, path) for r in runs])
        maes = [ripeness_mae(r) for r in runs]
        entry["ripeness MAE"] = dict(zip(("mean", "sd"), mean_sd(maes)), values=maes)
        entry["optimizer steps"] = dict(zip(("mean", "sd"), mean_sd([r["optimizer_steps"] for r in runs])),
                                        values=[r["optimizer_steps"] for r in runs])
        entry["train s"] = dict(zip(("mean", "sd"), mean_sd([r["train_seconds"] for r in runs])),
                                values=[r["train_seconds"] for r in runs])
        own = [r["ultralytics_own_val"] for r in runs if "ultralytics_own_val" in r]
        if own:
            entry["ultralytics own val"] = {
                f"{kind} {m}": dict(zip(("mean", "sd"), mean_sd([o[kind][m] for o in own])))
                for kind in ("box", "mask") for m in ("mAP50", "mAP50_95")}
        out[name] = entry
    return out


def paired(results: list[dict], a: str, b: str) -> dict:
    """Differences a − b of every figure, paired by seed: mean ± SD over the seeds both have."""
    runs_a = {r["seed"]: r for r in results if r["config"] == a}
    runs_b = {r["seed"]: r for r in results if r["config"] == b}
    seeds = sorted(set(runs_a) & set(runs_b))
    out = {"seeds": seeds}
    for label, path in FIGURES:
        diffs = [figure(runs_a[s], path) - figure(runs_b[s], path) for s in seeds]
        out[label] = dict(zip(("mean", "sd"), mean_sd(diffs)), values=diffs)
    maes = [(ripeness_mae(runs_a[s]), ripeness_mae(runs_b[s])) for s in seeds]
    diffs = [a_ - b_ for a_, b_ in maes if a_ is not None and b_ is not None]
    out["ripeness MAE"] = dict(zip(("mean", "sd"), mean_sd(diffs)), values=diffs)
    return out


def paired_by_head(results: list[dict], a: str, b: str) -> dict | None:
    """For two YOLO26 configurations scored with both heads (:func:`score_heads`): a − b of box / mask
    mAP50-95, paired by seed, for each head — the like-for-like comparison. None otherwise."""
    runs_a = {r["seed"]: r for r in results if r["config"] == a}
    runs_b = {r["seed"]: r for r in results if r["config"] == b}
    seeds = sorted(set(runs_a) & set(runs_b))
    if not seeds or not all("heads" in runs_a[s] and "heads" in runs_b[s] for s in seeds):
        return None
    out = {}
    for head in ("one2one", "one2many"):
        out[head] = {}
        for label, path in FIGURES:
            diffs = [figure({"measured": runs_a[s]["heads"][head]}, path)
                     - figure({"measured": runs_b[s]["heads"][head]}, path) for s in seeds]
            out[head][label] = dict(zip(("mean", "sd"), mean_sd(diffs)), values=diffs)
    return out


def ripeness_mae(result: dict):
    """The strawberry class's ripeness MAE of one run (None: a model without the ripeness branch)."""
    return result["measured"].get("strawberry", {}).get("ripeness_MAE")


def pm(stat: dict, digits: int = 3) -> str:
    if stat is None or math.isnan(stat.get("mean", float("nan"))):
        return "-"
    return f"{stat['mean']:.{digits}f} ± {stat['sd']:.{digits}f}"


def report_markdown(summary: dict, setup: dict) -> str:
    seeds = ", ".join(str(s) for s in setup["seeds"])
    lines = [f"Synthetic FaultData (`harvest data synth fault --train {setup['train']} --val {setup['val']} --size "
             f"{setup['size']} --seed {setup['data_seed']}`), imgsz {setup['imgsz']}, {setup['epochs']} epochs, batch "
             f"{setup['batch']}, CPU, {setup['threads']} thread per training, {setup['jobs']} trainings at a time; "
             f"training seeds {seeds} (one dataset). Every row is scored by the toolkit's evaluator on the whole val "
             "split with the same post-processing: conf 0.001, IoU 0.7, single-label NMS, 300 detections "
             "(YOLO26: each tool's default head — harvest's one-to-one top-k, ultralytics' one-to-many + NMS; "
             "score.json's `heads` holds both). Figures: mean ± sample SD over the seeds; all computed. "
             "Train seconds vary with the machine's load during each run (other jobs ran too); they are not a "
             "speed comparison (that is benchmarks/train_throughput.py).",
             "",
             "| configuration | seeds | optimizer steps | " + " | ".join(label for label, _ in FIGURES)
             + " | ripeness MAE | train s |",
             "|---|---|---|" + "---|" * (len(FIGURES) + 2)]
    for name, entry in summary["configs"].items():
        lines.append(f"| {name} | {len(entry['seeds'])} | {pm(entry['optimizer steps'], 0)} | "
                     + " | ".join(pm(entry[label]) for label, _ in FIGURES)
                     + f" | {pm(entry['ripeness MAE'])} | {pm(entry['train s'], 0)} |")
    lines += ["", "Paired differences (a − b, same seed), mean ± SD; a lower ripeness MAE is better:", "",
              "| comparison | seeds | " + " | ".join(label for label, _ in FIGURES) + " | ripeness MAE |",
              "|---|---|" + "---|" * (len(FIGURES) + 1)]
    for item in summary["comparisons"]:
        lines.append(f"| {item['title']}: {item['a']} − {item['b']} | "
                     f"{len(item['difference']['seeds'])} | "
                     + " | ".join(pm(item["difference"][label]) for label, _ in FIGURES)
                     + f" | {pm(item['difference'].get('ripeness MAE'))} |")
    heads = [item for item in summary["comparisons"] if "by head" in item]
    if heads:
        lines += ["", "YOLO26, the same head on both sides (a − b paired by seed; the rows above compare each tool's "
                  "default head: harvest's one-to-one top-k, ultralytics' one-to-many + NMS):", "",
                  "| comparison | head | " + " | ".join(label for label, _ in FIGURES) + " |",
                  "|---|---|" + "---|" * len(FIGURES)]
        for item in heads:
            for head, label in (("one2one", "one-to-one, top-k"), ("one2many", "one-to-many + NMS")):
                lines.append(f"| {item['a']} − {item['b']} | {label} | "
                             + " | ".join(pm(item["by head"][head][f]) for f, _ in FIGURES) + " |")
    own = {n: e["ultralytics own val"] for n, e in summary["configs"].items() if "ultralytics own val" in e}
    if own:
        lines += ["", "Ultralytics' own validator on its best.pt (multi-label NMS, its letterboxing; for reference):", ""]
        lines += [f"- {n}: " + ", ".join(f"{k.replace('_', '-')} {pm(v)}" for k, v in o.items()) for n, o in own.items()]
    lines += ["", "Not matched: the augmentation pipelines (each tool's own mosaic/affine/HSV; harvest has no hue "
              "jitter), the warm-up (ultralytics ramps its accumulation from 1 to nbs/batch during warm-up; harvest "
              "accumulates a constant round(nbs/batch) batches), weight-decay scaling, each tool's loss "
              "normalisation, and the assigner's 16 px small-box floor (ultralytics 8.4 applies it to YOLO11 too; "
              "harvest's YOLO11 profile keeps it off: `--set loss.min_box_side=16` turns it on). The optimizer-step column shows what each run actually took."]
    return "\n".join(lines)


def build_summary(results: list[dict], setup: dict) -> dict:
    configs = aggregate(results)
    comparisons = [{"title": title, "a": a, "b": b, "difference": paired(results, a, b)}
                   for title, a, b in COMPARISONS if a in configs and b in configs]
    for item in comparisons:
        by_head = paired_by_head(results, item["a"], item["b"])
        if by_head is not None:
            item["by head"] = by_head
    return {"setup": setup, "configs": configs, "comparisons": comparisons, "runs": results}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/compare_ultralytics", help="folder for data, runs and logs")
    parser.add_argument("--train", type=int, default=120, help="synthetic train images")
    parser.add_argument("--val", type=int, default=40, help="synthetic val images")
    parser.add_argument("--size", default="160", help="synthetic image size, S or WxH (S → S x 3S/4)")
    parser.add_argument("--imgsz", type=int, default=160, help="network input size for every training")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--data-seed", type=int, default=0, help="seed of the synthetic dataset (one for all runs)")
    parser.add_argument("--seeds", default="0,1,2", help="training seeds, comma separated")
    parser.add_argument("--family", default="yolo11", help=f"comma separated subset of {', '.join(FAMILIES)}")
    parser.add_argument("--configs", default=None, help=f"comma separated configuration names (default: the "
                                                         f"family's); known: {'; '.join(CONFIGS)}")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads for each training")
    parser.add_argument("--jobs", type=int, default=2, help="trainings at a time (one core each)")
    parser.add_argument("--ulvenv", default="/work/ulvenv", help="venv with ultralytics installed")
    parser.add_argument("--set", action="append", default=[], help="extra key=value for every harvest training")
    parser.add_argument("--force", action="store_true", help="retrain runs that already have a score.json")
    parser.add_argument("--report-only", action="store_true",
                        help="train nothing: aggregate the runs of --work that are already scored")
    parser.add_argument("--no-data", action="store_true", help="reuse WORK/fault instead of generating it")
    parser.add_argument("--name", default=None, help="artifact name (default compare_ultralytics_<family>)")
    parser.add_argument("--results", default=None, help="folder for <name>.json/.md (docs/results)")
    parser.add_argument("--note", action="append", default=[], help="a line added to the report (how runs were made)")
    args = parser.parse_args(argv)
    families = [f for f in args.family.split(",") if f]
    names = args.configs.split(",") if args.configs else [n for f in families for n in FAMILIES[f]]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        raise SystemExit(f"error: unknown configuration(s) {unknown}; known: {', '.join(CONFIGS)}")
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        results = [json.loads(p.read_text()) for name in names for seed in seeds
                   if (p := run_dir(work, name, seed) / "score.json").exists()]
        seeds = sorted({r["seed"] for r in results})
        names = [n for n in names if any(r["config"] == n for r in results)]
    else:
        if not (args.no_data and (work / "fault").exists()):
            make_data(work, args)
        results = run_matrix(work, names, seeds, args)
    setup = {k: getattr(args, k) for k in ("train", "val", "size", "imgsz", "epochs", "batch", "data_seed",
                                            "threads", "jobs")}
    setup.update({"seeds": seeds, "configs": names, "harvest_overrides": list(args.set), "notes": list(args.note)})
    summary = build_summary(results, setup)
    markdown = "\n\n".join([report_markdown(summary, setup), *args.note])
    print(markdown)
    if args.results:
        from common import write_result

        name = args.name or "compare_ultralytics_" + "_".join(families)
        write_result(Path(args.results), name, summary, markdown, threads=args.threads)
        print(f"wrote {Path(args.results) / name}.md and .json")


if __name__ == "__main__":
    main()
