"""Synthetic HarvestFlex data: procedural FaultData, GraspData, SnapData and SlipData.

Numpy + OpenCV only, no network and no stored images. The same seed writes byte-identical
files. Entry point: :func:`generate`; renderers for other code (e.g. the simulator drawing
micro-camera frames): :func:`render_fault_image`, :func:`render_grasp_frame`,
:func:`simulate_episode`, :func:`render_snap_episode`, :func:`episode_features`.
"""

from __future__ import annotations

from pathlib import Path

from harvest.datasets.synth.common import KINDS, SPLITS, parse_size
from harvest.datasets.synth.episodes import (Episode, episode_features, features_from_masks, render_snap_episode,
                                             simulate_episode, window_labels)
from harvest.datasets.synth.fault import FaultImage, render_fault_image
from harvest.datasets.synth.micro import render_grasp_frame, render_micro_frame
from harvest.errors import HarvestError

# Paper-sized defaults (SPEC §6): images for fault/grasp/snap, sequences for slip (about the
# paper's 2838 windows of 5+3 frames).
DEFAULT_COUNTS = {"fault": (2954, 779), "grasp": (786, 337), "snap": (691, 297), "slip": (153, 65)}
DEFAULT_SIZES = {"fault": (640, 480), "grasp": (640, 480), "snap": (640, 480), "slip": (160, 120)}

__all__ = ["generate", "summary_table", "render_fault_image", "render_grasp_frame", "render_micro_frame",
           "simulate_episode", "render_snap_episode", "episode_features", "features_from_masks",
           "window_labels", "Episode", "FaultImage", "KINDS", "DEFAULT_COUNTS", "DEFAULT_SIZES"]


def generate(kind: str, out_dir, train: int | None = None, val: int | None = None, size=None, seed: int = 0,
             depth: bool = False, depth_noise: bool = True, approach: int = 0) -> dict:
    """Generate one synthetic dataset into ``out_dir`` (created; must be empty or absent).

    Args:
        kind: fault | grasp | snap | slip.
        out_dir: destination folder.
        train, val: images per split for fault/grasp/snap (snap: frames, made of whole
            sequences, the last one cut to fit); for slip the number of sequences (all in one
            ``slip.csv``; the loader splits by sequence). None = the paper's sizes.
        size: ``S`` | ``"WxH"`` | ``(W, H)``; default 640×480 (slip: 160×120 internal masks).
        seed: same seed → byte-identical files.
        depth, depth_noise, approach: fault only: aligned 16-bit depth + camera.yaml + ground-truth
            points, with or without sensor noise, and gripper-approach sequences in split ``test``
            (see :func:`harvest.datasets.synth.writers.write_fault`).

    Returns:
        {"kind", "out", "size", "seed", "splits": {split: counts}, "files": number written}.
    """
    if kind not in KINDS:
        raise HarvestError(f"unknown synthetic dataset kind '{kind}'; choose one of {', '.join(KINDS)}")
    defaults = DEFAULT_COUNTS[kind]
    counts = {"train": defaults[0] if train is None else train, "val": defaults[1] if val is None else val}
    for split in SPLITS:
        if not isinstance(counts[split], int) or counts[split] < 0:
            raise HarvestError(f"--{split} must be a whole number >= 0, got {counts[split]!r}")
    if counts["train"] + counts["val"] == 0:
        raise HarvestError("--train and --val are both 0: nothing to generate; give e.g. --train 20 --val 5")
    if (depth or approach) and kind != "fault":
        raise HarvestError("--depth and --approach apply to 'fault' data only (arm-camera RGB-D frames)")
    if approach and not depth:
        raise HarvestError("--approach needs --depth (its sequences are measured against depth ground truth)")
    if not isinstance(approach, int) or approach < 0:
        raise HarvestError(f"--approach must be a whole number of sequences >= 0, got {approach!r}")
    width_height = parse_size(size, DEFAULT_SIZES[kind])
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise HarvestError("the output folder is not empty; choose a new folder (generation never mixes "
                           "with or overwrites existing data)", path=out)
    out.mkdir(parents=True, exist_ok=True)
    from harvest.datasets.synth.writers import WRITERS

    options = {"depth": depth, "depth_noise": depth_noise, "approach": approach} if depth else {}
    summary = WRITERS[kind](out, counts, width_height, int(seed), **options)
    return {"kind": kind, "out": str(out), "size": list(width_height), "seed": int(seed), **summary}


def summary_table(summary: dict):
    """A :class:`harvest.engine.tables.Table` of a :func:`generate` summary (one row per split)."""
    from harvest.engine.tables import Table

    splits = summary["splits"]
    keys = []
    for counts in splits.values():
        keys += [k for k, v in counts.items() if not isinstance(v, dict) and k not in keys]
    rows = [[split] + [counts.get(k, 0) for k in keys] for split, counts in splits.items()]
    w, h = summary["size"]
    notes = [f"{summary['files']} files in {summary['out']} ({w}x{h}, seed {summary['seed']})"]
    for split, counts in splits.items():
        if "lighting" in counts:
            notes.append(f"{split} lighting: " + ", ".join(f"{k} {v}" for k, v in counts["lighting"].items()))
    return Table(title=f"synthetic {summary['kind']} data", columns=["split"] + keys, rows=rows,
                 notes=notes, data=summary)
