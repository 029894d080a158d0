"""Write the four synthetic datasets in exactly the on-disk formats of SPEC §6.

- fault: ``images/{train,val}/NNNNNN.jpg`` + ``labels/{train,val}/NNNNNN.txt`` + ``data.yaml``
  (classes 0 strawberry, 1 hand; rows ``<cls> <ripeness> x1 y1 ...`` normalised, hand ripeness 2).
- grasp: ``{train,val}/{0_ripe,1_empty,2_unripe}/NNNNNN.jpg`` (ImageFolder).
- snap: YOLO layout with classes 0 strawberry, 1 background, frames named
  ``seqSSSS_fFFF.jpg``, plus ``states.csv`` (sequence,frame,split,image,state) and ``slip.csv``
  (the SlipData features of these very frames from their full-size ground-truth masks).
- slip: ``slip.csv`` (sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y,label).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np

from harvest.datasets.polygons import mask_to_polygon
from harvest.datasets.synth.common import SPLITS, image_rng, label_row, write_jpeg
from harvest.datasets.synth.episodes import (FEATURES, STATE_NAMES, episode_features,
                                             features_from_masks, render_snap_episode, simulate_episode)
from harvest.datasets.synth.fault import HAND_RIPENESS, render_fault_image
from harvest.datasets.synth.micro import GRASP_CLASSES, render_grasp_frame
from harvest.engine.csvrows import csv_text
from harvest.errors import HarvestError

# the paper's class totals in GraspData (389 ripe, 346 empty, 388 unripe): --train/--val are split
# over the classes in this ratio
GRASP_RATIO = (389, 346, 388)
SLIP_COLUMNS = ("sequence", "frame", *FEATURES, "label")
STATES_COLUMNS = ("sequence", "frame", "split", "image", "state")


def _progress(total: int, desc: str):
    """A tqdm bar on a terminal (stderr), nothing in CI or a pipe."""
    from harvest.engine.progress import interactive

    if not interactive():
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=False, dynamic_ncols=True, file=sys.stderr)


def _tick(bar) -> None:
    if bar is not None:
        bar.update(1)


def _close(bar) -> None:
    if bar is not None:
        bar.close()


def _data_yaml(out_dir: Path, names: tuple[str, ...]) -> Path:
    """Ultralytics-style dataset YAML without ``path:`` (root = its folder: the set can be moved)."""
    from harvest.datasets.writer import write_data_yaml

    return write_data_yaml(out_dir, list(names), "synthetic data written by 'harvest data synth'")


def write_fault(out_dir: Path, counts: dict[str, int], size: tuple[int, int], seed: int, depth: bool = False,
                depth_noise: bool = True, approach: int = 0) -> dict:
    """Render FaultData-like images and their visible-polygon labels. Returns the summary.

    ``depth``: also aligned 16-bit depth ``depth/<split>/NNNNNN.png``, ``camera.yaml`` and the
    ground-truth points ``truth/<split>.jsonl`` (:mod:`harvest.datasets.synth.depth`; ``depth_noise``
    False: exact planes). ``approach``: that many gripper-approach sequences in split ``test``
    (``images/test/seqSSSS_fFFF.jpg``; needs ``depth``).
    """
    if depth:
        from harvest.datasets.synth import depth as synth_depth
        from harvest.runtime.camera import camera_yaml

        camera = synth_depth.synthetic_camera(size)
    summary = {"splits": {}, "files": 0}
    bar = _progress(sum(counts.values()), "synth fault")
    for split in SPLITS:
        img_dir, lbl_dir = out_dir / "images" / split, out_dir / "labels" / split
        img_dir.mkdir(parents=True, exist_ok=True)
        lbl_dir.mkdir(parents=True, exist_ok=True)
        instances, lighting, backgrounds = Counter(), Counter(), 0
        truth = []
        for i in range(counts[split]):
            result = render_fault_image(image_rng(seed, "fault", split, i), size)
            rows = [label_row(inst.cls, inst.ripeness, inst.polygon, *size) for inst in result.instances]
            write_jpeg(img_dir / f"{i:06d}.jpg", result.image)
            (lbl_dir / f"{i:06d}.txt").write_text("".join(r + "\n" for r in rows))
            if depth:
                drng = synth_depth.depth_rng(seed, split, i)
                depths = synth_depth.instance_depths(drng, result.instances)
                (out_dir / "depth" / split).mkdir(parents=True, exist_ok=True)
                synth_depth.write_png16(out_dir / "depth" / split / f"{i:06d}.png",
                                        synth_depth.render_depth(result.instances, depths, size, camera, drng,
                                                                 depth_noise))
                truth.append(synth_depth.truth_record(f"{i:06d}", result.instances, depths, size, camera))
                summary["files"] += 1
            instances.update("strawberry" if inst.cls == 0 else "hand" for inst in result.instances)
            lighting[result.lighting] += 1
            backgrounds += not result.instances
            _tick(bar)
        summary["splits"][split] = {"images": counts[split], "strawberry": instances["strawberry"],
                                    "hand": instances["hand"], "backgrounds": backgrounds,
                                    "lighting": dict(sorted(lighting.items()))}
        summary["files"] += 2 * counts[split]
        if depth:
            synth_depth.write_json_lines(out_dir / "truth" / f"{split}.jsonl", truth)
            summary["files"] += 1
    _close(bar)
    yaml_path = _data_yaml(out_dir, ("strawberry", "hand"))
    summary["files"] += 1
    if depth:
        (out_dir / "camera.yaml").write_text(camera_yaml(camera))
        summary["files"] += 1
    if approach:
        summary["splits"]["test"] = _write_approach(out_dir, approach, size, seed, camera, depth_noise)
        summary["files"] += 3 * summary["splits"]["test"]["images"] + 1
        with open(yaml_path, "a", encoding="utf-8") as handle:
            handle.write("test: images/test  # gripper-approach sequences (harvest data synth fault --approach)\n")
    return summary


def _write_approach(out_dir: Path, sequences: int, size: tuple[int, int], seed: int, camera, noise: bool) -> dict:
    """``sequences`` gripper-approach sequences into split ``test`` with depth and truth (offsets cycled)."""
    from harvest.datasets.synth import depth as synth_depth

    img_dir, lbl_dir, dep_dir = (out_dir / k / "test" for k in ("images", "labels", "depth"))
    for folder in (img_dir, lbl_dir, dep_dir):
        folder.mkdir(parents=True, exist_ok=True)
    truth, frames = [], 0
    for s in range(sequences):
        offset = synth_depth.APPROACH_OFFSETS_MM[s % len(synth_depth.APPROACH_OFFSETS_MM)]
        rng = synth_depth.depth_rng(seed, "test", s)
        for _ in range(20):  # a scene with no room for the gripper at this offset: the same stream draws another
            try:
                sequence = list(synth_depth.approach_sequence(rng, size, camera, offset, noise=noise))
                break
            except synth_depth.GripperOffImage:
                continue
        else:
            raise HarvestError(f"could not place the gripper of approach sequence {s} in 20 scenes at {size[0]}x"
                               f"{size[1]}; use a larger --size")
        for f, (image, instances, depths, depth) in enumerate(sequence):
            name = f"seq{s:04d}_f{f:03d}"
            rows = [label_row(inst.cls, inst.ripeness, inst.polygon, *size) for inst in instances]
            write_jpeg(img_dir / f"{name}.jpg", image)
            (lbl_dir / f"{name}.txt").write_text("".join(r + "\n" for r in rows))
            synth_depth.write_png16(dep_dir / f"{name}.png", depth)
            record = synth_depth.truth_record(name, instances, depths, size, camera)
            record.update({"sequence": s, "designed_offset_mm": list(offset)})
            truth.append(record)
            frames += 1
    synth_depth.write_json_lines(out_dir / "truth" / "test.jsonl", truth)
    return {"images": frames, "sequences": sequences}


def split_by_ratio(total: int, ratio: tuple[int, ...]) -> list[int]:
    """Split ``total`` into integer parts proportional to ``ratio`` (largest remainder)."""
    exact = np.array(ratio, np.float64) * total / sum(ratio)
    parts = np.floor(exact).astype(int)
    for k in np.argsort(-(exact - parts), kind="stable")[: total - parts.sum()]:
        parts[k] += 1
    return [int(p) for p in parts]


def write_grasp(out_dir: Path, counts: dict[str, int], size: tuple[int, int], seed: int) -> dict:
    """Render GraspData-like class folders. Returns the summary."""
    summary = {"splits": {}, "files": 0}
    bar = _progress(sum(counts.values()), "synth grasp")
    for split in SPLITS:
        per_class = split_by_ratio(counts[split], GRASP_RATIO)
        index = 0
        for cls, n in enumerate(per_class):
            folder = out_dir / split / GRASP_CLASSES[cls]
            folder.mkdir(parents=True, exist_ok=True)
            for i in range(n):
                write_jpeg(folder / f"{i:06d}.jpg", render_grasp_frame(cls, image_rng(seed, "grasp", split, index), size))
                index += 1
                _tick(bar)
        summary["splits"][split] = {"images": counts[split], **dict(zip(GRASP_CLASSES, per_class))}
        summary["files"] += counts[split]
    _close(bar)
    return summary


def _feature_row(sequence: int, frame: int, features: np.ndarray, label: int) -> list:
    return [sequence, frame, *(f"{v:.6f}" for v in features), label]


def write_snap(out_dir: Path, counts: dict[str, int], size: tuple[int, int], seed: int) -> dict:
    """Render SnapData-like sequences until each split has ``counts[split]`` frames (the last
    sequence of a split is cut short to fit). Returns the summary."""
    summary = {"splits": {}, "files": 0}
    states_rows, slip_rows = [], []
    bar = _progress(sum(counts.values()), "synth snap")
    sequence = 0
    for split in SPLITS:
        img_dir, lbl_dir = out_dir / "images" / split, out_dir / "labels" / split
        img_dir.mkdir(parents=True, exist_ok=True)
        lbl_dir.mkdir(parents=True, exist_ok=True)
        written, local, states, instances = 0, 0, Counter(), Counter()
        while written < counts[split]:
            rng = image_rng(seed, "snap", split, local)
            episode = simulate_episode(rng)
            for f, (image, fruit, background) in enumerate(render_snap_episode(episode, size, rng)):
                if written >= counts[split]:
                    break
                name = f"seq{sequence:04d}_f{f:03d}"
                rows = []
                for cls, mask, ripeness in ((0, fruit, episode.scene.ripeness), (1, background, HAND_RIPENESS)):
                    polygon = mask_to_polygon(mask)
                    if polygon is not None:
                        rows.append(label_row(cls, round(ripeness, 3), polygon, *size))
                        instances[("strawberry", "background")[cls]] += 1
                write_jpeg(img_dir / f"{name}.jpg", image)
                (lbl_dir / f"{name}.txt").write_text("".join(r + "\n" for r in rows))
                state = int(episode.states[f])
                states_rows.append([sequence, f, split, f"images/{split}/{name}.jpg", state])
                slip_rows.append(_feature_row(sequence, f, features_from_masks(fruit, background), state))
                states[STATE_NAMES[state]] += 1
                written += 1
                _tick(bar)
            sequence += 1
            local += 1
        summary["splits"][split] = {"images": written, "sequences": local, **{s: states[s] for s in STATE_NAMES},
                                    "strawberry": instances["strawberry"], "background": instances["background"]}
        summary["files"] += 2 * written
    _close(bar)
    (out_dir / "states.csv").write_text(csv_text(STATES_COLUMNS, states_rows))
    (out_dir / "slip.csv").write_text(csv_text(SLIP_COLUMNS, slip_rows))
    _data_yaml(out_dir, ("strawberry", "background"))
    summary["files"] += 3
    return summary


def write_slip(out_dir: Path, counts: dict[str, int], size: tuple[int, int], seed: int) -> dict:
    """Simulate ``train + val`` sequences and write their per-frame features to ``slip.csv``.

    The CSV has no split column: the SlipData loader splits by sequence. ``size`` is the
    internal mask size the features are measured at (shares, so any size gives nearly the same).
    """
    from harvest.datasets.synth.episodes import window_labels

    rows = []
    frames, windows = Counter(), Counter()
    sequence = 0
    bar = _progress(sum(counts.values()), "synth slip")
    for split in SPLITS:
        for local in range(counts[split]):
            episode = simulate_episode(image_rng(seed, "slip", split, local))
            features = episode_features(episode, size)
            for f, (row, state) in enumerate(zip(features, episode.states)):
                rows.append(_feature_row(sequence, f, row, int(state)))
                frames[STATE_NAMES[int(state)]] += 1
            windows.update(STATE_NAMES[int(s)] for s in window_labels(episode.states))
            sequence += 1
            _tick(bar)
    _close(bar)
    (out_dir / "slip.csv").write_text(csv_text(SLIP_COLUMNS, rows))
    return {"splits": {"all": {"sequences": sequence, "frames": sum(frames.values()),
                               **{f"frames_{s}": frames[s] for s in STATE_NAMES},
                               **{f"windows_{s}": windows[s] for s in STATE_NAMES}}},
            "files": 1}


WRITERS = {"fault": write_fault, "grasp": write_grasp, "snap": write_snap, "slip": write_slip}
