"""``harvest reproduce perception``: the paper's perception table, measured beside the paper's values.

The paper compares YOLOv11 (detection only), YOLOv11-seg and SRR-Net on FaultData (classes
strawberry, hand), and reports SRR-Net on SnapData (strawberry, background). Here the three are
the ``det``, ``seg`` and ``srr`` variants of the same code path, trained on the same data with the
same budget (epochs, image size, batch, seed), each scored with its ``best.pt`` on the whole val
split. On synthetic data the values differ from the paper's; the point is the same comparison.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Iterable

from harvest.engine.tables import Table
from harvest.errors import HarvestError

MODELS = (("det", "YOLOv11"), ("seg", "YOLOv11-seg"), ("srr", "SRR-Net"))
METRICS = ("P", "R", "mAP50", "mAP50_95")


def paper_dataset(names: list[str]) -> str | None:
    """Which of the paper's datasets has these class names (order ignored), or None."""
    from harvest.reference import paper_tables

    wanted = sorted(n.lower() for n in names)
    for key, models in paper_tables()["perception"].items():
        if not isinstance(models, dict):
            continue
        classes = {c for per_class in models.values() for c in per_class}
        if sorted(classes) == wanted:
            return key
    return None


def _row(label: str, name: str, source: str, record: dict | None) -> list:
    record = record or {}
    row: list = [label, name, source]
    for kind in ("box", "mask"):
        values = record.get(kind) or {}
        row += [values.get(k) if values.get(k) is not None else float("nan") for k in METRICS]
    mae = record.get("ripeness_MAE")
    row.append(float("nan") if mae is None else mae)
    return row


def _strip(record: dict) -> dict:
    """The paper's keys only (box/mask P, R, mAP50, mAP50_95, ripeness_MAE, instances)."""
    out = {kind: {k: record[kind].get(k) for k in METRICS} for kind in ("box", "mask") if kind in record}
    for key in ("ripeness_MAE", "instances"):
        if key in record:
            out[key] = record[key]
    return out


def perception_table(measured: dict[str, dict], names: list[str], dataset_key: str | None,
                     seconds: dict[str, float], budget: str) -> Table:
    """Rows: model × (class…, all) × (measured, paper). ``measured[label]`` is evaluator output."""
    from harvest.reference import paper_tables

    paper = paper_tables()["perception"].get(dataset_key, {}) if dataset_key else {}
    columns = ["model", "class", "source", "box P", "box R", "box mAP50", "box mAP50-95",
               "mask P", "mask R", "mask mAP50", "mask mAP50-95", "ripeness MAE"]
    rows, data = [], {"dataset": dataset_key, "budget": budget, "train_seconds": dict(seconds), "models": {}}
    for _, label in MODELS:
        if label not in measured:
            continue
        data["models"][label] = {}
        for name in list(names) + ["all"]:
            mine = _strip(measured[label][name])
            theirs = (paper.get(label) or {}).get(name)
            rows.append(_row(label, name, "measured", mine))
            if theirs is not None:
                rows.append(_row(label, name, "paper", theirs))
            data["models"][label][name] = {"measured": mine, "paper": theirs}
    shown = [label for _, label in MODELS if label in measured]
    notes = [(f"same budget for {', '.join(shown)}: " if len(shown) > 1 else "budget: ") + budget
             + "; each scored with its best.pt on the whole val split"]
    if seconds:
        notes.append("training wall time: " + ", ".join(f"{k} {v / 60:.1f} min" for k, v in seconds.items()))
    if dataset_key is None:
        notes.append(f"class names {names} match none of the paper's datasets: no paper rows")
    else:
        notes.append(f"paper values: perception.{dataset_key} of reference/paper_tables.yaml "
                     "(YOLOv11 = variant det, YOLOv11-seg = seg, SRR-Net = srr)")
    notes.append("'-': not defined for that model/class (no masks for det, ripeness only for strawberry)")
    return Table(title=f"perception ({dataset_key or 'custom data'}): detection, segmentation, ripeness",
                 columns=columns, rows=rows, notes=notes, data=data, digits=3)


def reproduce_perception(data: str | Path, *, epochs: int | None = None, imgsz: int | None = None,
                         model: str = "n", batch: int | None = None, seed: int | None = None,
                         device: str | None = None, runs: str | Path | None = None,
                         overrides: Iterable[str] = ()) -> Table:
    """Train det, seg and srr on ``data`` with one budget and build the perception table.

    Runs go to ``runs/{det,seg,srr}`` (``runs`` default: a fresh ``runs/perception/exp*``).

    Raises:
        HarvestError: bad data or options (checked by the first training before any work).
    """
    from harvest.datasets.yolo import load_data_yaml
    from harvest.engine.run import new_run_dir
    from harvest.srrnet.train import train_srrnet

    spec = load_data_yaml(data)
    root = new_run_dir("perception", out=runs)
    for variant, _ in MODELS:
        if (root / variant).exists():
            raise HarvestError(f"'{variant}/' already exists here; pass a new --runs folder", root)
    measured, seconds, budget = {}, {}, ""
    for variant, label in MODELS:
        start = time.perf_counter()
        result = train_srrnet(data, model=model, variant=variant, epochs=epochs, imgsz=imgsz, batch=batch,
                              seed=seed, device=device, out=root / variant, overrides=list(overrides))
        seconds[label] = time.perf_counter() - start
        measured[label] = result["results"]
        if not budget:
            from harvest.engine.checkpoint import load_checkpoint

            t = load_checkpoint(result["last"])["config"]["train"]
            budget = (f"srrnet_{model}, {t['epochs']} epochs, imgsz {t['imgsz']}, batch {t['batch']}, "
                      f"seed {t['seed']}, device {t['device']}")
    return perception_table(measured, spec.names, paper_dataset(spec.names), seconds, budget)
