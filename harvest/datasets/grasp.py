"""GraspData: micro-camera frames in class folders (torchvision ImageFolder layout), and its Dataset.

    GRASP_DIR/
        train/0_ripe/*.jpg   train/1_empty/*.jpg   train/2_unripe/*.jpg     (or train/0, train/1, train/2)
        val/0_ripe/...       val/1_empty/...       val/2_unripe/...

Class ids follow the paper (SPEC §4): 0 = ripe strawberry held, 1 = empty grasp, 2 = unripe held.
Augmentation keeps colour honest: ripe vs unripe is a colour decision, so there is no hue or
saturation jitter — only flips, a scale/translate crop, and brightness/contrast changes that
scale all channels alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, WeightedRandomSampler

from harvest.datasets.images import inspect_image, is_image_file, outside_folder, read_image
from harvest.datasets.problems import Problem
from harvest.errors import HarvestError

GRASP_NAMES = ["ripe", "empty", "unripe"]
CLASS_FOLDERS = {"0": 0, "0_ripe": 0, "1": 1, "1_empty": 1, "2": 2, "2_unripe": 2}
SPLITS = ("train", "val")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class GraspSplit:
    """The usable images of one split: ``files[i]`` has class ``labels[i]``."""

    root: Path
    split: str
    files: list[Path]
    labels: list[int]
    problems: list[Problem]

    def counts(self) -> list[int]:
        return [self.labels.count(c) for c in range(len(GRASP_NAMES))]


def scan_split(root: str | Path, split: str, decode: bool = False) -> GraspSplit:
    """List ``root/split`` class folders and check every image (header, size, truncation).

    Problems (never raised, returned): ``missing_split``, ``unknown_folder``, ``missing_class``,
    ``empty_class``, ``not_an_image``, ``path_outside`` (a symbolic link out of its class folder), and the image problems of ``harvest.datasets.images``.
    Unusable images are left out of ``files``.
    """
    root = Path(root)
    base = root / split
    problems: list[Problem] = []
    files: list[Path] = []
    labels: list[int] = []
    if not base.is_dir():
        problems.append(Problem("missing_split", str(base), f"no '{split}/' folder; GraspData needs "
                                "train/ and val/, each with 0_ripe/, 1_empty/, 2_unripe/ (or 0/, 1/, 2/)"))
        return GraspSplit(root, split, files, labels, problems)
    seen: set[int] = set()
    for entry in sorted(base.iterdir()):
        if entry.name.startswith("."):
            continue
        if not entry.is_dir():
            problems.append(Problem("unknown_file", str(entry), "file outside a class folder is ignored; move "
                                    "it into 0_ripe/, 1_empty/ or 2_unripe/", skips_image=False))
            continue
        if entry.name not in CLASS_FOLDERS:
            problems.append(Problem("unknown_folder", str(entry), "unknown class folder is ignored; valid: "
                                    + ", ".join(CLASS_FOLDERS), skips_image=False))
            continue
        label = CLASS_FOLDERS[entry.name]
        seen.add(label)
        found = 0
        for path in sorted(entry.rglob("*")):
            if not path.is_file() or path.name.startswith("."):
                continue
            if not is_image_file(path):
                problems.append(Problem("not_an_image", str(path), "not an image file (by extension); "
                                        "remove it or convert it to JPEG/PNG"))
                continue
            escape = outside_folder(entry, path, path.relative_to(entry).as_posix())
            if escape:  # a link out of the class folder is never read
                problems.append(Problem("path_outside", str(path), f"{escape}; file left out"))
                continue
            info, image_problems = inspect_image(path, decode=decode)
            if image_problems:
                problems.extend(image_problems)
                continue
            files.append(path)
            labels.append(label)
            found += 1
        if found == 0:
            problems.append(Problem("empty_class", str(entry), "class folder holds no usable image; add "
                                    "images or remove the folder", skips_image=False))
    for label in range(len(GRASP_NAMES)):
        if label not in seen:
            problems.append(Problem("missing_class", str(base), f"no folder for class {label} "
                                    f"({GRASP_NAMES[label]}); add {label}_{GRASP_NAMES[label]}/",
                                    skips_image=False))
    return GraspSplit(root, split, files, labels, problems)


def check_grasp(root: str | Path, decode: bool = True) -> list[Problem]:
    """Every problem of a GraspData folder (both splits); empty list when it is clean."""
    root = Path(root)
    if not root.is_dir():
        return [Problem("missing_dataset", str(root), "GraspData folder not found; check the path")]
    problems: list[Problem] = []
    for split in SPLITS:
        problems.extend(scan_split(root, split, decode=decode).problems)
    return problems


def load_split(root: str | Path, split: str) -> GraspSplit:
    """:func:`scan_split`, raising when the split cannot train or score anything.

    Raises:
        HarvestError: folder missing, or a split without any usable image.
    """
    root = Path(root)
    if not root.is_dir():
        raise HarvestError("GraspData folder not found; check the path", root)
    found = scan_split(root, split)
    fatal = [p for p in found.problems if p.kind == "missing_split"]
    if fatal:
        raise HarvestError(fatal[0].message, fatal[0].path)
    if not found.files:
        raise HarvestError(f"no usable image in {split}/; run 'harvest data check {root} --kind grasp' "
                           "for the reasons", root / split)
    return found


def resize_square(image: np.ndarray, imgsz: int) -> np.ndarray:
    """(H, W, 3) uint8 → (imgsz, imgsz, 3) uint8; area interpolation when shrinking (no aliasing)."""
    h, w = image.shape[:2]
    interp = cv2.INTER_AREA if (h > imgsz or w > imgsz) else cv2.INTER_LINEAR
    return cv2.resize(image, (imgsz, imgsz), interpolation=interp)


def to_tensor(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB → (3, H, W) float32, ImageNet-normalised (what the classifier expects)."""
    x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(3, 1, 1)
    return (x - mean) / std


def preprocess(image: np.ndarray, imgsz: int) -> torch.Tensor:
    """A camera frame (H, W, 3) uint8 RGB → (1, 3, imgsz, imgsz) model input."""
    return to_tensor(resize_square(image, imgsz)).unsqueeze(0)


def augment(image: np.ndarray, cfg: dict) -> np.ndarray:
    """Colour-honest augmentation of one (S, S, 3) uint8 RGB image; draws from torch's RNG only.

    ``cfg`` keys: ``fliplr``, ``flipud`` (probabilities), ``scale_min`` (smallest crop side as a
    share of the image, 1 = off), ``brightness``, ``contrast`` (max relative change, 0 = off).
    torch's RNG (not NumPy's) so the draws are restored exactly on resume and differ per worker.
    """
    size = image.shape[0]
    u = torch.rand(7).tolist()
    out = image
    if u[0] < cfg["fliplr"]:
        out = out[:, ::-1]
    if u[1] < cfg["flipud"]:
        out = out[::-1]
    scale_min = float(cfg["scale_min"])
    if scale_min < 1.0:
        side = max(8, int(round(size * (scale_min + (1.0 - scale_min) * u[2]))))
        x0 = int((size - side) * u[3])
        y0 = int((size - side) * u[4])
        out = cv2.resize(np.ascontiguousarray(out[y0:y0 + side, x0:x0 + side]), (size, size),
                         interpolation=cv2.INTER_LINEAR)
    out = np.ascontiguousarray(out).astype(np.float32)
    # one factor for all channels: brightness and contrast never change hue
    brightness = 1.0 + cfg["brightness"] * (2.0 * u[5] - 1.0)
    contrast = 1.0 + cfg["contrast"] * (2.0 * u[6] - 1.0)
    mean = out.mean()
    out = (out - mean) * contrast + mean * brightness
    return np.clip(out, 0, 255).astype(np.uint8)


class GraspDataset(Dataset):
    """Images of one split, resized to ``imgsz``; ``(image (3, S, S) float32, label int)`` per item.

    Args:
        split: from :func:`load_split`.
        imgsz: square side in pixels.
        augment_cfg: the ``augment`` config section, or None for evaluation (no augmentation).
        cache: keep the resized uint8 images in memory after the first read (a few hundred
            frames at 224 px are ~45 MB).
    """

    def __init__(self, split: GraspSplit, imgsz: int, augment_cfg: dict | None = None, cache: bool = True):
        self.files = list(split.files)
        self.labels = list(split.labels)
        self.imgsz = int(imgsz)
        self.augment_cfg = augment_cfg
        self.cache = cache
        self._images: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.files)

    def image(self, index: int) -> np.ndarray:
        if index in self._images:
            return self._images[index]
        image = resize_square(read_image(self.files[index]), self.imgsz)
        if self.cache:
            self._images[index] = image
        return image

    def __getitem__(self, index: int) -> tuple[torch.Tensor, int]:
        image = self.image(index)
        if self.augment_cfg is not None:
            image = augment(image, self.augment_cfg)
        return to_tensor(image), self.labels[index]


def balanced_sampler(labels: list[int], generator: torch.Generator) -> WeightedRandomSampler:
    """Draws every class equally often (with replacement), one epoch = ``len(labels)`` draws."""
    counts = np.bincount(np.asarray(labels), minlength=len(GRASP_NAMES)).astype(np.float64)
    weights = [1.0 / counts[c] for c in labels]
    return WeightedRandomSampler(weights, num_samples=len(labels), replacement=True, generator=generator)
