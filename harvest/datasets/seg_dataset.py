"""``YoloSegDataset``: FaultData / SnapData (or any ultralytics YOLO-seg dataset) for training and eval.

Construction scans the split through the label cache and runs every check of ``harvest data
check``; images with a problem that makes them unusable are skipped with a warning on stderr (one
summary line, then one line per problem). Images are decoded lazily in ``__getitem__``; a file that
became unreadable after the scan is warned about once and replaced by the next usable image, so an
epoch never crashes on data.

Batch layout produced by :func:`collate` (B images of S × S, N instances in the batch)::

    images     (B, 3, S, S) float32 in [0, 1], RGB, letterboxed (or augmented)
    batch_idx  (N,) int64   which image each instance belongs to
    classes    (N,) int64
    boxes      (N, 4) float32 xyxy, pixels of the S × S input
    ripeness   (N,) float32, NaN where unknown (mask it out of the ripeness loss and MAE)
    masks      (N, S/stride, S/stride) uint8 {0, 1}: each instance's polygon rasterised at the mask
               prototypes' resolution (stride 4 in YOLO11-seg), aligned with the rows above; the
               mask loss crops and compares per instance, so no overlap resolution is needed
    polygons   list of N (K_i, 2) float32 tensors, pixels of the S × S input
    scale      (B, 2) float32 (sx, sy); pad (B, 2) float32 (left, top); orig_size (B, 2) int64 (H, W):
               original = (input − pad) / scale (see transforms.unletterbox_*); augmented items carry
               scale 1, pad 0, orig_size (S, S) since they have no single original
    paths      list of B image paths ('' for mosaics)
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from harvest.datasets.cache import load_split
from harvest.datasets.images import read_image
from harvest.datasets.rle import fill_polygon
from harvest.datasets.sample import Sample
from harvest.datasets.transforms import AUGMENT_DEFAULTS, augment, letterbox, tight_boxes
from harvest.datasets.yolo import DatasetSpec, ImageEntry, load_data_yaml
from harvest.errors import HarvestError

MAX_WARNING_LINES = 50  # per-problem lines printed at construction; `harvest data check` lists all


@dataclass
class LoadedSample(Sample):
    """A Sample ready for the model, with what is needed to map it back to the original image.

    Attributes:
        scale: (sx, sy); pad: (left, top) px; orig_size: (H, W) of the original image.
    """

    scale: tuple[float, float] = (1.0, 1.0)
    pad: tuple[float, float] = (0.0, 0.0)
    orig_size: tuple[int, int] = (0, 0)


def warn_skipped(split: str, entries: list[ImageEntry], split_problems, stream=None) -> int:
    """Print the construction-time warning; returns the number of skipped images."""
    stream = stream or sys.stderr
    skipped = [e for e in entries if not e.usable]
    fixed = [p for e in entries for p in e.problems if not p.skips_image] + list(split_problems)
    if not skipped and not fixed:
        return 0
    print(f"warning: {split}: skipped {len(skipped)} of {len(entries)} images with problems, "
          f"{len(fixed)} minor problem(s) handled in memory (run 'harvest data check' for the full list)",
          file=stream)
    lines = [p for e in skipped for p in e.problems if p.skips_image] + fixed
    for p in lines[:MAX_WARNING_LINES]:
        print(f"  {p}", file=stream)
    if len(lines) > MAX_WARNING_LINES:
        print(f"  ... and {len(lines) - MAX_WARNING_LINES} more", file=stream)
    return len(skipped)


class YoloSegDataset(Dataset):
    """One split of a YOLO-seg dataset.

    Args:
        data: dataset YAML or a folder holding one.
        split: 'train', 'val' or 'test'.
        imgsz: side S of the square model input, px.
        augment: apply the training pipeline (mosaic, affine, HSV, flips) instead of a letterbox.
        augment_cfg: overrides of ``transforms.AUGMENT_DEFAULTS`` (the ``augment:`` config block).
        seed: with :meth:`set_epoch`, fixes every random augmentation (per item, so worker-independent).
        cache: use the label cache (see ``cache.py``).

    ``dataset[i]`` is a :class:`LoadedSample`; ``dataset.load_sample(i)`` the original (un-resized) Sample.

    Raises:
        HarvestError: invalid DATA, or no usable image in the split.
    """

    def __init__(self, data, split: str = "train", imgsz: int = 640, augment: bool = False,
                 augment_cfg: dict | None = None, seed: int = 0, cache: bool = True, verbose: bool = True):
        self.spec: DatasetSpec = load_data_yaml(data)
        self.split, self.imgsz, self.augment, self.seed = split, int(imgsz), augment, int(seed)
        self.augment_cfg = {**AUGMENT_DEFAULTS, **(augment_cfg or {})}
        scan = load_split(self.spec, split, cache=cache)
        self.skipped = warn_skipped(split, scan.entries, scan.split_problems) if verbose else \
            sum(not e.usable for e in scan.entries)
        self.entries = [e for e in scan.entries if e.usable]
        if not self.entries:
            raise HarvestError(f"split '{split}' has no usable image ({len(scan.entries)} found); "
                               "run 'harvest data check' on it", self.spec.yaml_path)
        self.names = self.spec.names
        self.epoch = 0
        self._failed: set[int] = set()

    def __len__(self) -> int:
        return len(self.entries)

    def set_epoch(self, epoch: int) -> None:
        """Change the augmentation stream (call once per epoch)."""
        self.epoch = int(epoch)

    def load_sample(self, index: int) -> Sample:
        """The original image with its instances in pixels. Raises HarvestError when unreadable."""
        entry = self.entries[index]
        image = read_image(entry.image)
        h, w = image.shape[:2]
        polygons = [p * np.array([w, h], np.float32) for p in entry.rows.polygons]
        return Sample(image=image, polygons=polygons, boxes=tight_boxes(polygons),
                      classes=entry.rows.classes.copy(), ripeness=entry.rows.ripeness.copy(),
                      path=str(entry.image))

    def _load_robust(self, index: int) -> Sample:
        for step in range(len(self.entries)):
            i = (index + step) % len(self.entries)
            if i in self._failed:
                continue
            try:
                return self.load_sample(i)
            except HarvestError as exc:
                self._failed.add(i)
                print(f"warning: {exc}; skipping this image for the rest of the run", file=sys.stderr)
        raise HarvestError(f"no image of split '{self.split}' can be read any more", self.spec.yaml_path)

    def __getitem__(self, index: int) -> LoadedSample:
        if self.augment:
            rng = np.random.default_rng([self.seed, self.epoch, int(index)])
            s = augment(self._load_robust, int(index), len(self.entries), self.imgsz, self.augment_cfg, rng)
            size = (self.imgsz, self.imgsz)
            return LoadedSample(s.image, s.polygons, s.boxes, s.classes, s.ripeness, s.path,
                                (1.0, 1.0), (0.0, 0.0), size)
        original = self._load_robust(int(index))
        s, params = letterbox(original, self.imgsz)
        return LoadedSample(s.image, s.polygons, s.boxes, s.classes, s.ripeness, s.path,
                            params.scale, (float(params.pad[0]), float(params.pad[1])), params.orig_size)


def polygon_masks(polygons: list[np.ndarray], height: int, width: int, stride: int = 1) -> np.ndarray:
    """Rasterise pixel polygons of an image of (height, width) at 1/``stride`` resolution.

    Returns:
        (N, ceil(height/stride), ceil(width/stride)) uint8 in {0, 1}; a mask pixel is set exactly
        when its centre lies inside the polygon (so a mask's area matches the polygon's area). The
        fill is :func:`harvest.datasets.rle.fill_polygon`, the one evaluation rasterises ground
        truth with, so training and evaluation masks of a polygon are the same pixels.
    """
    mh, mw = -(-height // stride), -(-width // stride)
    out = np.zeros((len(polygons), mh, mw), bool)
    for i, poly in enumerate(polygons):
        if len(poly) >= 3:
            fill_polygon(out[i], np.asarray(poly, np.float64).reshape(-1, 2) / stride)
    return out.view(np.uint8)


def collate(items: list[LoadedSample], mask_stride: int = 4) -> dict:
    """Stack items into the batch described in this module's docstring.

    Use ``functools.partial(collate, mask_stride=k)`` for a model whose prototypes are at stride k.
    """
    images = torch.from_numpy(np.stack([it.image for it in items])).permute(0, 3, 1, 2).float().div_(255.0)
    _, _, h, w = images.shape
    batch_idx = np.concatenate([np.full(len(it), b, np.int64) for b, it in enumerate(items)])
    polygons = [p for it in items for p in it.polygons]
    masks = [polygon_masks(it.polygons, h, w, mask_stride) for it in items]
    return {
        "images": images.contiguous(),
        "batch_idx": torch.from_numpy(batch_idx),
        "classes": torch.from_numpy(np.concatenate([it.classes for it in items]).astype(np.int64)),
        "boxes": torch.from_numpy(np.concatenate([it.boxes.reshape(-1, 4) for it in items]).astype(np.float32)),
        "ripeness": torch.from_numpy(np.concatenate([it.ripeness for it in items]).astype(np.float32)),
        "masks": torch.from_numpy(np.concatenate(masks)),
        "polygons": [torch.from_numpy(np.asarray(p, np.float32)) for p in polygons],
        "scale": torch.tensor([it.scale for it in items], dtype=torch.float32),
        "pad": torch.tensor([it.pad for it in items], dtype=torch.float32),
        "orig_size": torch.tensor([it.orig_size for it in items], dtype=torch.int64),
        "paths": [it.path for it in items],
    }
