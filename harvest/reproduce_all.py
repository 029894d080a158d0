"""``harvest reproduce all``: every reproduced table from given data and weights (or a demo folder).

Nothing is trained here: the perception, grasp and slip tables score the weights given; the
compensation, cycle-time and success-rate tables come from the runtime (the success-rate table
runs the simulated harvest on the trained grasp/slip models when they are given).

A demo folder (``harvest demo --out DIR``) has this layout, which ``--demo DIR`` reads:

    DIR/data/{fault,snap,grasp,slip}/            synthetic datasets
    DIR/data/slip_extracted.csv                  SlipData extracted by the SnapData SRR-Net
    DIR/runs/{srrnet_fault,srrnet_snap,grasp,slip}/weights/best.pt
    DIR/runs/srrnet_fault_{det,seg}/weights/best.pt  (optional baselines for the perception table)
    DIR/tables/<name>.{json,md}                  what this module writes
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Callable, Optional, Sequence

from harvest.engine.tables import Table, write_tables
from harvest.errors import HarvestError

TABLE_NAMES = ("compensation", "cycle_time", "success_rate", "perception", "grasp", "slip")


@dataclass
class ReproduceInputs:
    """Data and weights for the reproductions; any left None skips the tables that need it."""

    fault_data: Optional[Path] = None
    fault_weights: Optional[Path] = None
    snap_data: Optional[Path] = None
    snap_weights: Optional[Path] = None
    grasp_data: Optional[Path] = None
    grasp_weights: Optional[Path] = None
    slip_data: Optional[Path] = None
    slip_weights: Optional[Path] = None
    slip_extracted: Optional[Path] = None
    fault_det_weights: Optional[Path] = None  # the YOLOv11 row: variant det on FaultData
    fault_seg_weights: Optional[Path] = None  # the YOLOv11-seg row: variant seg on FaultData

    @classmethod
    def from_demo(cls, root: str | Path) -> "ReproduceInputs":
        """The inputs of a ``harvest demo`` folder (missing pieces stay None)."""
        root = Path(root)
        if not root.is_dir():
            raise HarvestError("demo folder not found; run 'harvest demo' first or pass --demo DIR", root)
        data, runs = root / "data", root / "runs"

        def existing(path: Path) -> Optional[Path]:
            return path if path.exists() else None

        return cls(fault_data=existing(data / "fault"), fault_weights=existing(runs / "srrnet_fault/weights/best.pt"),
                   snap_data=existing(data / "snap"), snap_weights=existing(runs / "srrnet_snap/weights/best.pt"),
                   grasp_data=existing(data / "grasp"), grasp_weights=existing(runs / "grasp/weights/best.pt"),
                   slip_data=existing(data / "slip/slip.csv"), slip_weights=existing(runs / "slip/weights/best.pt"),
                   slip_extracted=existing(data / "slip_extracted.csv"),
                   fault_det_weights=existing(runs / "srrnet_fault_det/weights/best.pt"),
                   fault_seg_weights=existing(runs / "srrnet_fault_seg/weights/best.pt"))

    def merged(self, **given) -> "ReproduceInputs":
        """A copy with the non-None ``given`` fields replaced."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update({k: Path(v) for k, v in given.items() if v is not None})
        return ReproduceInputs(**values)


def _perception(inputs: ReproduceInputs, device: str) -> list[Table]:
    """SRR-Net (and the det/seg baselines when given) scored on the FaultData and SnapData val splits."""
    from harvest.engine.checkpoint import load_checkpoint
    from harvest.srrnet.reproduce import paper_dataset, perception_table
    from harvest.srrnet.val import evaluate_srrnet

    tables = []
    fault_models = {"YOLOv11": inputs.fault_det_weights, "YOLOv11-seg": inputs.fault_seg_weights,
                    "SRR-Net": inputs.fault_weights}
    for data, models in ((inputs.fault_data, fault_models), (inputs.snap_data, {"SRR-Net": inputs.snap_weights})):
        models = {label: w for label, w in models.items() if w is not None}
        if data is None or "SRR-Net" not in models:
            continue
        measured = {label: evaluate_srrnet(w, data, "val", device=device).data for label, w in models.items()}
        ckpt = load_checkpoint(models["SRR-Net"], expect={"task": "srrnet"})
        names = list(ckpt["names"])
        t = ckpt["config"]["train"]
        budget = (f"{ckpt['model']}, {t['epochs']} epochs, imgsz {t['imgsz']}, batch {t['batch']}, "
                  f"seed {t['seed']} (weights {models['SRR-Net']})")
        tables.append(perception_table(measured, names, paper_dataset(names), {}, budget))
    return tables


def reproduce_all(inputs: ReproduceInputs, out_dir: str | Path | None = None, *, cycles: int = 2000,
                  trials: int = 300, seed: int = 0, device: str = "cpu", snap_in_loop: bool = False,
                  approach_cycles: int = 0, approach_size: Optional[tuple[int, int]] = None,
                  overrides: Sequence[str] = (), log: Callable[[str], None] = print) -> dict[str, list[Table]]:
    """Build every table the inputs allow; write each to ``out_dir/<name>.json`` and ``.md``.

    Args:
        inputs: data and weights (None fields skip what needs them; the skip is logged).
        out_dir: folder for the table files (None: not written).
        cycles: simulated cycles for the cycle-time table. trials: per scenario for success rate.
        snap_in_loop: the simulated slip decisions read SnapData SRR-Net features of rendered
            frames (``inputs.snap_weights``) instead of the episodes' ground-truth features.
        approach_cycles: with ``inputs.fault_weights``, this many simulated cycles whose compensation
            Δ is measured from rendered RGB-D frames through that SRR-Net
            (:func:`harvest.locate.measured_compensation_table`); 0 = off. approach_size: (W, H) of
            those frames (default: 320×240, FaultData's size in the demo).
        overrides: ``--set`` items for ``configs/harvestflex.yaml`` (runtime tables).

    Returns:
        ``{table name: [Table, ...]}`` in ``TABLE_NAMES`` order.
    """
    from harvest.runtime.reproduce_compensation import compensation_tables
    from harvest.runtime.reproduce_cycles import cycle_time_report

    steps: list[tuple[str, Callable[[], list[Table]]]] = [
        ("compensation", lambda: compensation_tables() + _measured_compensation(inputs, approach_cycles, approach_size,
                                                                              seed, overrides, device)),
        ("cycle_time", lambda: [cycle_time_report(cycles, seed, overrides)]),
        ("success_rate", lambda: _success_rate(inputs, trials, seed, overrides, snap_in_loop)),
        ("perception", lambda: _perception(inputs, device)),
        ("grasp", lambda: _grasp(inputs, device, out_dir)),
        ("slip", lambda: _slip(inputs, out_dir)),
    ]
    results: dict[str, list[Table]] = {}
    for name, step in steps:
        start = time.perf_counter()
        tables = step()
        if not tables:
            log(f"reproduce {name}: skipped (its data or weights were not given)")
            continue
        results[name] = tables
        if out_dir is not None:
            for suffix in (".json", ".md"):
                write_tables(tables, Path(out_dir) / f"{name}{suffix}", provenance=True)
        log(f"reproduce {name}: {len(tables)} table(s) in {time.perf_counter() - start:.1f}s")
    return results


def _success_rate(inputs: ReproduceInputs, trials: int, seed: int, overrides: Sequence[str],
                  snap_in_loop: bool) -> list[Table]:
    """The success-rate table with the configured confusions and, when models are given, on them."""
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import success_rate_table

    tables = [success_rate_table(trials, seed, overrides)]
    if inputs.grasp_weights is not None or inputs.slip_weights is not None:
        weights = ModelWeights(inputs.grasp_weights, inputs.slip_weights,
                               inputs.snap_weights if snap_in_loop and inputs.slip_weights is not None else None)
        tables.append(success_rate_table(trials, seed, overrides, weights=weights))
    return tables


def _measured_compensation(inputs: ReproduceInputs, cycles: int, size: Optional[tuple[int, int]], seed: int,
                           overrides: Sequence[str], device: str) -> list[Table]:
    """The compensation stage measured through the FaultData SRR-Net (empty when off or without weights)."""
    if cycles <= 0 or inputs.fault_weights is None:
        return []
    from harvest.locate import measured_compensation_table

    return [measured_compensation_table(inputs.fault_weights, cycles, seed, overrides, size or (320, 240), device)]


def _grasp(inputs: ReproduceInputs, device: str, out_dir) -> list[Table]:
    from harvest.classifiers.eval_grasp import evaluate_grasp

    if inputs.grasp_data is None or inputs.grasp_weights is None:
        return []
    png = Path(out_dir) / "grasp_confusion_matrix.png" if out_dir is not None else None
    return [evaluate_grasp(inputs.grasp_weights, inputs.grasp_data, device=device, confusion_png=png)]


def _slip(inputs: ReproduceInputs, out_dir) -> list[Table]:
    from harvest.classifiers.eval_slip import evaluate_slip

    if inputs.slip_data is None or inputs.slip_weights is None:
        return []
    plots = Path(out_dir) / "slip_sequences" if out_dir is not None else None
    tables, _ = evaluate_slip(inputs.slip_weights, inputs.slip_data, split="auto", plots=plots, max_plots=6)
    if inputs.slip_extracted is not None:
        extracted, _ = evaluate_slip(inputs.slip_weights, inputs.slip_extracted, split="all", max_plots=0)
        extracted[0].title += " — on features extracted by the SnapData SRR-Net"
        tables.append(extracted[0])
    return tables
