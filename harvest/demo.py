"""``harvest demo``: the whole method on a machine with nothing but the toolkit.

Stages (each prints a header; trainings show their own per-epoch bars):

 1-4  generate synthetic FaultData, SnapData, GraspData and SlipData
 5    train SRR-Net on FaultData (and, when configured, the det/seg baselines on the same budget)
 6    fine-tune it on SnapData (initialised from the FaultData weights, SPEC §5)
 7    extract SlipData from the SnapData sequences with the fine-tuned SRR-Net
 8    train the grasp classifier (MobileNetV3-Small)
 9    train the slip classifier (LSTM) on SlipData
 10   reproduce every table (compensation, cycle time, success rate on the trained models,
      perception, grasp, slip) into ``DIR/tables`` as JSON and Markdown, with plots

Sizes and budgets come from ``configs/demo.yaml`` (profiles ``quick`` and ``paper``).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Callable, Iterable, Optional

from harvest.datasets.synth.common import parse_size
from harvest.engine.config import load_config
from harvest.engine.provenance import provenance, provenance_line
from harvest.engine.durable import durable_write_text as atomic_write_text
from harvest.engine.tables import Table, fmt
from harvest.errors import HarvestError
from harvest.reproduce_all import ReproduceInputs, reproduce_all

PROFILES = ("quick", "paper")


def demo_dir(out: str | Path | None) -> Path:
    """``out`` if given (it must be absent or empty), else the first free ``runs/demo``, ``runs/demo2``, …"""
    if out is not None:
        path = Path(out)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise HarvestError("the demo folder must be new or empty; pass another --out or delete it", path)
        path.mkdir(parents=True, exist_ok=True)
        return path
    index = 1
    while True:
        path = Path("runs") / ("demo" if index == 1 else f"demo{index}")
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            index += 1


class _Stages:
    """Prints ``[k/N] title`` before and the elapsed time after each stage; keeps the timings."""

    def __init__(self, total: int, log: Callable[[str], None]):
        self.total, self.log, self.done, self.seconds = total, log, 0, {}

    def run(self, title: str, fn: Callable[[], object]):
        self.done += 1
        self.log(f"\n== [{self.done}/{self.total}] {title} ==")
        start = time.perf_counter()
        result = fn()
        self.seconds[title] = time.perf_counter() - start
        self.log(f"   done in {self.seconds[title]:.0f}s")
        return result


def run_demo(out: str | Path | None = None, profile: str = "quick", overrides: Iterable[str] = (),
             log: Callable[[str], None] = print) -> dict:
    """Run the demo into a fresh folder; return the summary (also written to ``DIR/summary.json``).

    Raises:
        HarvestError: an unknown profile, a non-empty ``out``, or a bad ``--set`` override.
    """
    from harvest.classifiers.extract import extract_slip_features
    from harvest.classifiers.train_grasp import train_grasp
    from harvest.classifiers.train_slip import train_slip
    from harvest.datasets.synth import generate
    from harvest.srrnet.train import train_srrnet

    if profile not in PROFILES:
        raise HarvestError(f"unknown --profile '{profile}'; use one of {', '.join(PROFILES)}")
    cfg = load_config("demo", overrides)[profile]
    baselines = list(cfg["srrnet"]["baselines"])
    if any(v not in ("det", "seg") for v in baselines):
        raise HarvestError(f"{profile}.srrnet.baselines takes det and/or seg, got {baselines}", "--set")
    root = demo_dir(out)
    data, runs, tables_dir = root / "data", root / "runs", root / "tables"
    seed, device = int(cfg["seed"]), str(cfg["device"])
    s = cfg["srrnet"]
    stages = _Stages(10 + len(baselines), log)
    log(f"harvest demo, profile '{profile}', into {root}")

    for kind in ("fault", "snap", "grasp", "slip"):
        c = cfg[kind]
        stages.run(f"generate synthetic {kind} data ({c['train']} train / {c['val']} val)",
                   lambda c=c, kind=kind: generate(kind, data / kind, c["train"], c["val"], c.get("size"), seed))

    fault = stages.run(f"train SRR-Net-{s['model']} on FaultData ({s['epochs']} epochs, {s['imgsz']} px)",
                       lambda: train_srrnet(data / "fault", arch=s["arch"], model=s["model"], variant="srr", epochs=s["epochs"],
                                            imgsz=s["imgsz"], batch=s["batch"], device=device, seed=seed,
                                            out=runs / "srrnet_fault", overrides=s["overrides"]))
    for variant in baselines:
        stages.run(f"train the {variant} baseline on FaultData (same budget)",
                   lambda variant=variant: train_srrnet(data / "fault", arch=s["arch"], model=s["model"], variant=variant,
                                                        epochs=s["epochs"], imgsz=s["imgsz"], batch=s["batch"],
                                                        device=device, seed=seed, out=runs / f"srrnet_fault_{variant}",
                                                        overrides=s["overrides"]))
    snap = stages.run(f"fine-tune SRR-Net on SnapData ({s['snap_epochs']} epochs, {s['snap_imgsz']} px)",
                      lambda: train_srrnet(data / "snap", arch=s["arch"], model=s["model"], variant="srr", epochs=s["snap_epochs"],
                                           imgsz=s["snap_imgsz"], batch=s["batch"], device=device, seed=seed,
                                           out=runs / "srrnet_snap", weights=fault["best"], overrides=s["overrides"]))
    extracted = data / "slip_extracted.csv"
    features = stages.run("extract SlipData from the SnapData sequences with the fine-tuned SRR-Net",
                          lambda: extract_slip_features(snap["best"], data / "snap", extracted))
    g = cfg["grasp_train"]
    grasp = stages.run(f"train the grasp classifier ({g['epochs']} epochs, {g['imgsz']} px)",
                       lambda: train_grasp(data / "grasp", epochs=g["epochs"], imgsz=g["imgsz"], batch=g["batch"],
                                           device=device, seed=seed, out=runs / "grasp", overrides=g["overrides"]))
    sl = cfg["slip_train"]
    slip = stages.run(f"train the slip classifier ({sl['epochs']} epochs)",
                      lambda: train_slip(data / "slip" / "slip.csv", out=runs / "slip", epochs=sl["epochs"],
                                         batch=sl["batch"], device=device, seed=seed, overrides=sl["overrides"], log=log))

    inputs = ReproduceInputs.from_demo(root)
    sim = cfg["simulate"]
    tables = stages.run("reproduce every table (terminal, JSON, Markdown, plots)",
                        lambda: reproduce_all(inputs, tables_dir, cycles=int(sim["cycles"]), trials=int(sim["trials"]),
                                              seed=seed, device=device, snap_in_loop=bool(sim["snap_in_loop"]),
                                              approach_cycles=int(sim["approach_cycles"]) if sim["approach_in_loop"] else 0,
                                              approach_size=parse_size(cfg["fault"]["size"], (320, 240)), log=log))
    atomic_write_text(tables_dir / "slip_features.md", features.to_markdown())
    plots = _collect_plots(root, runs, tables_dir)
    summary = _summary(root, profile, stages.seconds, fault, snap, grasp, slip, tables, plots)
    record = provenance()
    atomic_write_text(root / "summary.json", json.dumps({**summary, "provenance": record}, indent=2, default=str)
                      + "\n")
    atomic_write_text(root / "summary.md", provenance_line(record) + "\n\n" + summary_table(summary).to_markdown())
    for name, items in tables.items():
        for table in items:
            log("\n" + table.to_terminal())
    log("\n" + summary_table(summary).to_terminal())
    return summary


def _collect_plots(root: Path, runs: Path, tables_dir: Path) -> list[str]:
    """Copy each run's curves and confusion matrix to ``DIR/plots`` (names prefixed by the run)."""
    plots_dir = root / "plots"
    plots_dir.mkdir(exist_ok=True)
    found = []
    for png in sorted(runs.glob("*/*.png")):
        target = plots_dir / f"{png.parent.name}_{png.name}"
        shutil.copyfile(png, target)
        found.append(str(target))
    found += [str(p) for p in sorted(tables_dir.rglob("*.png"))]
    return found


def _metric(table_data: Optional[dict], *keys) -> Optional[float]:
    node = table_data
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node if isinstance(node, (int, float)) else None


def _summary(root, profile, seconds, fault, snap, grasp, slip, tables, plots) -> dict:
    grasp_data = tables["grasp"][0].data if "grasp" in tables else None
    slip_data = tables["slip"][0].data if "slip" in tables else None
    figures = {
        "FaultData box mAP50-95 (all)": _metric(fault["results"], "all", "box", "mAP50_95"),
        "FaultData mask mAP50-95 (all)": _metric(fault["results"], "all", "mask", "mAP50_95"),
        "FaultData ripeness MAE": _metric(fault["results"], "strawberry", "ripeness_MAE"),
        "SnapData mask mAP50-95 (all)": _metric(snap["results"], "all", "mask", "mAP50_95"),
        "grasp accuracy (val)": _metric(grasp_data, "measured", "accuracy"),
        "slip macro-F1 (val)": slip.get("best_fitness"),
        "slip F1 slipping (val)": _metric(slip_data, "measured", "1", "F1"),
    }
    # the compensation stage measured from rendered RGB-D frames by the FaultData SRR-Net
    for table in tables.get("compensation", []):
        if "measured from rendered" in table.title:
            d = table.data
            figures["compensation: |measured − true Δ| median (mm)"] = d["delta_xy_error_mm"]["median"]
            figures["compensation: |measured − true Δ| p90 (mm)"] = d["delta_xy_error_mm"]["p90"]
            figures["compensation: decisions agreeing with the true Δ (%)"] = (
                None if d["decision_agreement"] is None else 100 * d["decision_agreement"])
            figures["compensation: cycles with a measured Δ"] = f"{d['measured_cycles']}/{d['cycles']}"
    # the headline field success: the simulated harvest deciding with the trained models
    for table in tables.get("success_rate", []):
        if "trained models" in table.title:
            for name, entry in table.data.items():
                figures[f"field success with the trained models: {name} (%)"] = 100 * entry["measured"]["rate"]
    files = {name: [str(root / "tables" / f"{name}{ext}") for ext in (".json", ".md")] for name in tables}
    return {"profile": profile, "folder": str(root), "figures": figures,
            "stage_seconds": {k: round(v, 1) for k, v in seconds.items()},
            "total_seconds": round(sum(seconds.values()), 1), "tables": files, "plots": plots,
            "weights": {"srrnet_fault": str(fault["best"]), "srrnet_snap": str(snap["best"]),
                        "grasp": str(grasp["best"]), "slip": str(slip["best"])}}


def summary_table(summary: dict) -> Table:
    """The one-screen summary: headline figures, then where every file is."""
    rows = [[name, fmt(value, 3) if isinstance(value, float) else fmt(value)]
            for name, value in summary["figures"].items()]
    rows.append(["total time", f"{summary['total_seconds'] / 60:.1f} min"])
    for name, paths in summary["tables"].items():
        rows.append([f"table: {name}", paths[1]])
    for name, path in summary["weights"].items():
        rows.append([f"weights: {name}", path])
    rows.append(["plots", f"{len(summary['plots'])} PNG in {Path(summary['folder']) / 'plots'} and tables/"])
    return Table(title=f"harvest demo ({summary['profile']}) — {summary['folder']}", columns=["what", "value"],
                 rows=rows, notes=["synthetic data: the figures show the method end to end, not the paper's "
                                   "numbers; the paper's values are beside ours in each table"])
