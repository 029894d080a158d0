"""Training SRR-Net through the shared engine (``harvest train srrnet``).

    train_srrnet(DATA, model="n", variant="srr", epochs=25, imgsz=256, batch=16, seed=0, out=RUN)

What one run does: the train split through the augmentation pipeline (mosaic closed in the last
``train.close_mosaic`` epochs), batches with any number of instances per image, the
:class:`~harvest.srrnet.loss.SRRLoss` of the variant, SGD or AdamW (no weight decay on BatchNorm
weights and biases) with a linear warm-up and a decaying LR, EMA weights, AMP on CUDA, gradient
clipping, and after every epoch a validation of the EMA weights (:func:`harvest.srrnet.val.validate`,
conf 0.001), a ``results.csv`` row, ``weights/last.pt`` (atomic) and ``best.pt`` on the best
fitness (see ``val.py``), and ``results.png``; ``labels.jpg`` before the first epoch, and after the
last, ``best.pt`` on the whole val split with its plots in the run folder (PR / F1 / P / R curves,
``confusion_matrix.png``, ``val_batch0_{labels,pred}.jpg``; :mod:`harvest.srrnet.plots`).
``harvest.engine.loop.fit`` runs the epochs and makes ``resume`` exact. Under ``torchrun`` the same call trains with DDP (``ddp.py``).
"""

from __future__ import annotations

import functools
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Iterable

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from harvest.engine.run import check_resume_weights, options_to_overrides, resolve_run
from harvest.errors import HarvestError

# command-line options and the config keys they set
OPTION_KEYS = {"arch": "model.arch", "model": "model.scale", "variant": "model.variant", "epochs": "train.epochs",
               "imgsz": "train.imgsz", "batch": "train.batch", "device": "train.device", "seed": "train.seed",
               "workers": "train.workers"}
AUTO_SGD_FROM_STEPS = 10000  # optimizer "auto": below this many steps AdamW converges faster (as YOLO decides)
OPTIMIZERS = ("auto", "sgd", "adamw", "musgd")
# MuSGD: parameters whose names start so learn at train.muon_head_lr_gain × the LR — YOLO26 boosts its
# class branches (both heads) and the semantic branch (tests/srrnet/test_train_weights.py checks the names)
MUSGD_BOOSTED = ("head.cls.", "head.o2o_cls.", "head.proto.semantic.")


def validate_config(cfg: dict) -> None:
    """Refuse impossible settings before any data is read (``train.imgsz`` is rounded up to a multiple of
    32 in place)."""
    from harvest.srrnet.families import families
    from harvest.srrnet.model import SCALES, VARIANTS
    from harvest.srrnet.val import check_imgsz

    t, m = cfg["train"], cfg["model"]
    if m["arch"] not in families():
        raise HarvestError(f"unknown model.arch '{m['arch']}'; use one of {', '.join(families())}", "--arch")
    if m["scale"] not in SCALES:
        raise HarvestError(f"unknown model scale '{m['scale']}'; use one of {', '.join(SCALES)}", "--model")
    if m["variant"] not in VARIANTS:
        raise HarvestError(f"unknown variant '{m['variant']}'; use one of {', '.join(VARIANTS)}", "--variant")
    for key in ("epochs", "batch"):
        if t[key] < 1:
            raise HarvestError(f"train.{key} must be at least 1, got {t[key]}", f"--{key}")
    t["imgsz"] = check_imgsz(int(t["imgsz"]))  # rounded up to a multiple of 32, with a warning
    if t["workers"] < 0:
        raise HarvestError(f"train.workers must be >= 0, got {t['workers']}", "--workers")
    if t["optimizer"] not in OPTIMIZERS:
        raise HarvestError(f"unknown train.optimizer '{t['optimizer']}'; use {', '.join(OPTIMIZERS)}", "--set")
    if not t["lr"] > 0:
        raise HarvestError(f"train.lr must be positive, got {t['lr']}", "--set")
    from harvest.engine.schedule import WARMUP_SHAPES

    if t["warmup_shape"] not in WARMUP_SHAPES:
        raise HarvestError(f"unknown train.warmup_shape '{t['warmup_shape']}'; use {' or '.join(WARMUP_SHAPES)}",
                           "--set")
    if t["close_mosaic"] < 0:
        raise HarvestError(f"train.close_mosaic must be >= 0, got {t['close_mosaic']}", "--set")
    if t["precise_bn"] < 0:  # its type is checked with every key's (engine/config.py)
        raise HarvestError(f"train.precise_bn must be a number of images >= 0 (0: off), got {t['precise_bn']}",
                           "--set")
    if t["save_period"] < 0:
        raise HarvestError(f"train.save_period must be >= 0 epochs (0: off), got {t['save_period']}", "--set")
    if t["patience"] < 0:
        raise HarvestError(f"train.patience must be >= 0 epochs (0: no early stopping), got {t['patience']}", "--set")
    side = cfg["loss"].get("min_box_side")
    if side is not None and (isinstance(side, bool) or not isinstance(side, (int, float)) or side < 0):
        raise HarvestError(f"loss.min_box_side must be null or a number of pixels >= 0, got {side!r}", "--set")
    if cfg["loss"].get("mask_assign") not in (None, True, False):
        raise HarvestError(f"loss.mask_assign must be null, true or false, got {cfg['loss']['mask_assign']!r}", "--set")
    from harvest.srrnet.assign import OVERLAPS
    from harvest.srrnet.loss_e2e import RIPENESS_WEIGHTINGS

    weighting = cfg["loss"]["ripeness_weighting"]
    if weighting not in RIPENESS_WEIGHTINGS:
        raise HarvestError(f"unknown loss.ripeness_weighting '{weighting}'; use {' or '.join(RIPENESS_WEIGHTINGS)}",
                           "--set")

    if cfg["loss"]["overlap"] not in OVERLAPS:
        raise HarvestError(f"unknown loss.overlap '{cfg['loss']['overlap']}'; use {' or '.join(OVERLAPS)}", "--set")
    if cfg["val"]["every"] < 1:
        raise HarvestError(f"val.every must be at least 1, got {cfg['val']['every']}", "--set")


def accumulation(t: dict) -> int:
    """Batches per optimizer step: ``round(nbs / batch)`` (at least 1) when ``train.nbs`` is set,
    else 1 (a step per batch). ``nbs: 64`` is ultralytics' nominal batch."""
    if t.get("nbs") in (None, 0):
        return 1
    if int(t["nbs"]) < 1:
        raise HarvestError(f"train.nbs must be a positive number of images or null, got {t['nbs']}", "--set")
    return max(int(round(int(t["nbs"]) / int(t["batch"]))), 1)


def build_optimizer(model: nn.Module, cfg: dict, num_classes: int, total_steps: int) -> torch.optim.Optimizer:
    """SGD (Nesterov) or AdamW with two groups: conv/linear weights decay, BatchNorm weights and biases do not;
    or MuSGD (:mod:`harvest.engine.musgd`: Muon + SGD on conv/linear weights, SGD on the rest).

    ``auto`` picks AdamW at lr ``0.002·5/(4+nc)`` (beta1 0.9) for runs under 10000 optimizer steps and
    otherwise SGD (yolo11) or MuSGD (yolo26) at 0.01, momentum 0.9 — ultralytics' rule (8.4 picks
    MuSGD for every family; the paper's YOLO11 profile keeps the SGD of the ultralytics it used):
    adaptive steps learn faster in short runs, SGD generalises in long ones.
    """
    t = cfg["train"]
    kind, lr, momentum = t["optimizer"], float(t["lr"]), float(t["momentum"])
    if kind == "auto":
        from harvest.srrnet.families import family

        long_run = family(cfg["model"]["arch"]).long_run_optimizer
        kind, lr, momentum = ("adamw", round(0.002 * 5 / (4 + num_classes), 6), 0.9) \
            if total_steps < AUTO_SGD_FROM_STEPS else (long_run, 0.01, 0.9)
    if kind == "musgd":
        from harvest.engine.musgd import MuSGD, muon_param_groups

        groups = muon_param_groups(model, float(t["weight_decay"]), MUSGD_BOOSTED, float(t["muon_head_lr_gain"]), lr)
        return MuSGD(groups, lr=lr, momentum=momentum, nesterov=True, muon_scale=float(t["muon_scale"]),
                     sgd_scale=float(t["muon_sgd_scale"]))
    decay, no_decay = [], []
    for module in model.modules():
        for name, p in module.named_parameters(recurse=False):
            if not p.requires_grad:
                continue
            is_norm = isinstance(module, nn.modules.batchnorm._BatchNorm)
            (no_decay if is_norm or name == "bias" or p.ndim <= 1 else decay).append(p)
    groups = [{"params": decay, "weight_decay": float(t["weight_decay"])},
              {"params": no_decay, "weight_decay": 0.0}]
    if kind == "sgd":
        return torch.optim.SGD(groups, lr=lr, momentum=momentum, nesterov=True)
    return torch.optim.AdamW(groups, lr=lr, betas=(momentum, 0.999))


def init_from_weights(model: nn.Module, path: str | Path) -> tuple[list[str], list[str]]:
    """Copy every tensor of ``path`` whose name and shape fit ``model``; returns (loaded, skipped) names.

    A checkpoint for other classes leaves the class-logit layers at their fresh initialisation
    (their shapes differ); everything else — backbone, neck, box, mask and ripeness branches — is
    taken over, as fine-tuning FaultData weights on SnapData wants (SPEC §5).

    Raises:
        HarvestError: the file is not a checkpoint/state dict, or nothing in it fits.
    """
    from harvest.engine.checkpoint import load_state_dict_file

    source = load_state_dict_file(path)
    own = model.state_dict()
    loaded = [k for k, v in own.items() if k in source and tuple(source[k].shape) == tuple(v.shape)]
    skipped = [k for k in own if k not in loaded]
    if not loaded:
        raise HarvestError("no tensor of these weights fits this SRR-Net (another architecture or scale?); pass "
                           "weights of an SRR-Net of the same --model scale", path)
    model.load_state_dict({k: source[k] for k in loaded}, strict=False)
    return loaded, skipped


class EpochCalibration(torch.utils.data.Dataset):
    """The training items of one epoch at fixed indices: ``items[(epoch, i)]`` of an
    :class:`~harvest.srrnet.ddp.EpochItems`, i.e. those images exactly as that epoch's augmentation made
    them (mosaic open or closed, the same random stream, which is keyed by seed, epoch and index and
    draws nothing from the training's generators)."""

    def __init__(self, items, epoch: int, indices: list[int]):
        self.items, self.epoch, self.indices = items, int(epoch), list(indices)

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int):
        return self.items[(self.epoch, self.indices[k])]


def _images(items) -> torch.Tensor:
    from harvest.datasets.seg_dataset import collate

    return collate(items, mask_stride=4)["images"]


def precise_bn_loader(items, epoch: int, t: dict) -> DataLoader | None:
    """The images :func:`~harvest.engine.batchnorm.recalibrate_batchnorm` recomputes the BatchNorm statistics
    on after ``epoch`` (0-based): up to ``train.precise_bn`` training images spread evenly over the split,
    augmented as that epoch trained on them (``items``: the run's :class:`~harvest.srrnet.ddp.EpochItems`),
    in batches of ``train.batch`` (the batch size the statistics were trained with). None when
    ``precise_bn`` is 0.

    Why: the running averages (momentum 0.03) follow the weights over ~30 steps; right after the warm-up
    of a short real-photo run the weights move faster than that, and the evaluated network normalised
    with statistics of older weights (docs/training.md, issue 26). Recomputed, the statistics are the
    population statistics of the training distribution for the current weights — Wu & Johnson 2021,
    "Rethinking 'Batch' in BatchNorm" ("precise BN"). The training distribution, not plain
    letterboxed images: measured on the real photos (``benchmarks/bn_probe.py``, ``docs/results/bn_probe.md``)
    statistics of un-augmented images scored below those of the augmented ones in 8 of 10 epochs on box
    mAP50-95 (equal in one, above in one) and in all 10 on mask.
    """
    count = int(t["precise_bn"])
    if count <= 0:
        return None
    picked = sorted({int(i) for i in np.linspace(0, len(items) - 1, min(count, len(items))).round()})
    return DataLoader(EpochCalibration(items, epoch, picked), batch_size=int(t["batch"]), shuffle=False,
                      num_workers=int(t["workers"]), collate_fn=_images)


def data_fingerprint(train_set, val_set) -> str:
    """Digest of both splits' image and label files (path, size): a resumed run must see the same data."""
    from harvest.engine.run import fingerprint

    rows = []
    for split, dataset in (("train", train_set), ("val", val_set)):
        root = dataset.spec.root
        for entry in dataset.entries:
            for path in (entry.image, entry.label):
                try:
                    rel = path.relative_to(root).as_posix()
                except ValueError:
                    rel = path.as_posix()
                rows.append((split, rel, path.stat().st_size if path.exists() else -1))
    return fingerprint(rows)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def train_srrnet(data: str | Path | None, *, arch: str | None = None, model: str | None = None,
                 variant: str | None = None,
                 epochs: int | None = None, imgsz: int | None = None, batch: int | None = None,
                 device: str | None = None, seed: int | None = None, workers: int | None = None,
                 out: str | Path | None = None, resume: str | Path | None = None,
                 weights: str | Path | None = None, overrides: Iterable[str] = ()) -> dict:
    """Train SRR-Net on a YOLO-seg dataset (FaultData/SnapData layout).

    Args:
        data: dataset YAML or a folder holding one (on resume: None → the run's data).
        arch (yolo11 | yolo26), model, variant, epochs, imgsz, batch, device, seed, workers:
            command-line options; None →
            ``configs/srrnet.yaml`` (or, on resume, the run's value; a differing one is refused).
        out: run folder (default ``runs/srrnet/exp*``). resume: a run folder or its ``last.pt``.
        weights: local checkpoint/state dict to initialise from (tensors that do not fit are skipped).
        overrides: ``--set key=value`` items.

    Returns:
        ``{"run_dir", "best", "last", "best_fitness", "results", "table"}``: ``results`` is the
        evaluator output of ``best.pt`` on the whole val split, ``table`` its :class:`Table`
        (None on ranks other than 0).
    """
    from harvest.datasets.seg_dataset import YoloSegDataset, collate
    from harvest.engine.batchnorm import recalibrate_batchnorm
    from harvest.engine.device import select_device
    from harvest.engine.ema import ModelEMA
    from harvest.engine.loop import RunSpec, check_resume, fit, warn
    from harvest.engine.plots import plot_results
    from harvest.engine.registry import build_model
    from harvest.engine.run import new_run_dir, write_args
    from harvest.engine.schedule import build_scheduler
    from harvest.engine.seed import seed_everything
    from harvest.srrnet import ddp
    from harvest.srrnet.families import family
    from harvest.srrnet.val import metrics_row, no_ripeness_classes, validate

    check_resume_weights(resume, weights)
    options = {"arch": arch, "model": model, "variant": variant, "epochs": epochs, "imgsz": imgsz, "batch": batch,
               "device": device, "seed": seed, "workers": workers}
    cfg, root, resumed = resolve_run("srrnet", data, options_to_overrides(options, OPTION_KEYS, overrides, "srrnet"),
                                     resume, "DATA")
    validate_config(cfg)
    t, vcfg, m = cfg["train"], cfg["val"], cfg["model"]
    dist = ddp.dist_from_env()
    dev = ddp.init_distributed(dist, select_device(t["device"]))
    if t["batch"] < dist.world_size:
        raise HarvestError(f"--batch {t['batch']} is smaller than the {dist.world_size} processes; "
                           "give every process at least one image", "--batch")
    train_set = YoloSegDataset(root, "train", t["imgsz"], augment=True, augment_cfg=cfg["augment"],
                               seed=int(t["seed"]), cache=bool(t["cache"]), verbose=dist.is_main)
    val_set = YoloSegDataset(root, "val", t["imgsz"], augment=False, cache=bool(t["cache"]), verbose=dist.is_main)
    names = list(train_set.names)
    skip = no_ripeness_classes(names)
    fam = family(m["arch"])
    model_name, model_kwargs = fam.model_spec(m, len(names))
    spec = RunSpec(task="srrnet", model_name=model_name, model_kwargs=model_kwargs, names=names,
                   config=cfg, data_fingerprint=data_fingerprint(train_set, val_set),
                   extra={"data": str(train_set.spec.yaml_path.resolve()), "imgsz": int(t["imgsz"])})

    generator = seed_everything(int(t["seed"]), deterministic=bool(t["deterministic"]))
    net = build_model(spec.model_name, **model_kwargs)
    if weights is not None:
        loaded, skipped = init_from_weights(net, weights)
        if dist.is_main:
            shown = ", ".join(skipped[:8]) + (f", … ({len(skipped) - 8} more)" if len(skipped) > 8 else "")
            warn(f"initialised {len(loaded)} of {len(loaded) + len(skipped)} tensors from {weights}"
                 + (f"; re-initialised {len(skipped)} that do not fit (e.g. the class head): {shown}"
                    if skipped else ""))
    if len(train_set) < 2:  # BatchNorm cannot normalise a batch of one image in training mode
        raise HarvestError(f"the train split has {len(train_set)} usable image(s); training needs at least 2 "
                           "(run 'harvest data check' to see which images were skipped and why)", train_set.spec.yaml_path)
    net = net.to(dev)
    # the run folder appears only once every input, --weights included, has been accepted
    if resumed is None and out is not None and ((Path(out) / "results.csv").exists() or (Path(out) / "weights").exists()):
        # checked on every rank before rank 0 creates anything, so no process is left waiting for another
        raise HarvestError("this folder already holds a run; pass --resume to continue it or choose another --out",
                           out)
    scratch = None
    if resumed is not None:
        ckpt, last = resumed
        check_resume(ckpt, last, spec)
        run_dir = last.parent.parent
    elif dist.is_main:
        run_dir = new_run_dir("srrnet", out=out)
        write_args(run_dir, cfg, {"data": spec.extra["data"], "weights": str(weights) if weights else None,
                                  "world_size": dist.world_size})
        from harvest.srrnet.plots import plot_labels

        plot_labels(train_set.entries, names, run_dir / "labels.jpg")
    if not dist.is_main:  # other ranks write their (identical) checkpoints to a scratch folder, deleted at the end
        scratch = Path(tempfile.mkdtemp(prefix=f"harvest-rank{dist.rank}-"))
        run_dir = scratch
    ema = ModelEMA(net, decay=float(t["ema_decay"]), tau=float(t["ema_tau"])) if t["ema"] else None
    trained = ddp.DDPView(net, dev) if dist.enabled else net

    start_epoch = int(resumed[0]["epoch"]) if resumed is not None else 0
    sampler = ddp.EpochSampler(len(train_set), generator, start_epoch, dist.rank, dist.world_size)
    items = ddp.EpochItems(train_set, int(t["epochs"]), int(t["close_mosaic"]))
    per_rank = max(1, int(t["batch"]) // dist.world_size)
    train_loader = DataLoader(items, batch_size=per_rank, sampler=sampler, num_workers=int(t["workers"]),
                              collate_fn=functools.partial(collate, mask_stride=4), persistent_workers=False,
                              pin_memory=dev.type == "cuda")
    steps_per_epoch = len(train_loader)  # batches per epoch
    accumulate = accumulation(t)
    total_steps = int(t["epochs"]) * steps_per_epoch // accumulate  # optimizer steps
    optimizer = build_optimizer(net, cfg, len(names), total_steps)
    # warm-up counted in batches (ultralytics counts iterations), converted to optimizer steps; at most
    # epochs - 1 epochs, so the last epoch always trains at the decayed rate (ultralytics 8.4's rule)
    warm_epochs = min(float(t["warmup_epochs"]), max(int(t["epochs"]) - 1, 0))
    warmup = max(int(round(warm_epochs * steps_per_epoch)), int(t["warmup_min_steps"])) \
        // accumulate if t["warmup_epochs"] > 0 else 0
    scheduler = build_scheduler(optimizer, total_steps=total_steps, warmup_steps=warmup, kind=t["schedule"],
                                final_fraction=float(t["final_lr_fraction"]), warmup_shape=t["warmup_shape"])
    criterion = fam.build_loss(cfg, len(names), m["variant"], no_ripeness_classes=skip)
    needs_masks = m["variant"] != "det"
    world = dist.world_size

    def train_step(model_, batch_, device_, *, epoch: int, step: int):
        images = batch_["images"].to(device_, non_blocking=True)
        targets = {k: batch_[k].to(device_, non_blocking=True) for k in ("batch_idx", "classes", "boxes", "ripeness")}
        if needs_masks:
            targets["masks"] = batch_["masks"].to(device_, non_blocking=True)
        # the epoch: YOLO26's ProgLoss weighs its branches by it
        parts = criterion(model_(images), targets, image_size=tuple(images.shape[-2:]), epoch=epoch)
        if world > 1:  # DDP averages gradients over processes: scale back to the gradient of the full batch
            parts["loss"] = parts["loss"] * world
        return parts

    max_val = int(vcfg["max_images_cpu"]) if dev.type == "cpu" else 0
    both_heads = bool(vcfg["one_to_many"]) and fam.end_to_end
    post = cfg["postprocess"]

    def evaluate(model_, device_, *, epoch: int):
        # every epoch and on every process (the same images, no random numbers): the saved weights carry
        # BatchNorm statistics of themselves, not the running averages of older weights
        calibration = precise_bn_loader(items, epoch, t)
        if calibration is not None:
            recalibrate_batchnorm(ddp.unwrap(model_), calibration, device_, int(t["precise_bn"]))
        last_epoch = epoch + 1 == int(t["epochs"])
        if not dist.is_main or not (last_epoch or (epoch + 1) % int(vcfg["every"]) == 0):
            return {"fitness": None}
        scoring = dict(conf=float(vcfg["conf"]), iou=float(vcfg["iou"]), max_det=int(vcfg["max_det"]),
                       multi_label=bool(vcfg["multi_label"]), batch=int(vcfg["batch"]), max_images=max_val,
                       ripe_threshold=float(post["ripe_threshold"]))
        results = validate(ddp.unwrap(model_), val_set, device_, **scoring)
        row = metrics_row(results)
        row["seconds"] = results["all"]["seconds"]
        if both_heads:  # also the one-to-many head with NMS, logged beside (best.pt still follows the one-to-one)
            other = validate(ddp.unwrap(model_), val_set, device_, one_to_many=True, **scoring)
            row.update((f"o2m_{key}", value) for key, value in metrics_row(other).items())
            row["seconds"] += other["all"]["seconds"]
        return row

    if dist.is_main:
        _log(f"{spec.model_name} {m['variant']}: {len(train_set)} train / {len(val_set)} val images "
             f"({', '.join(names)}), imgsz {t['imgsz']}, batch {t['batch']}"
             + (f" over {world} processes" if world > 1 else "")
             + (f", {steps_per_epoch} steps/epoch" if accumulate == 1 else
                f", {steps_per_epoch} batches/epoch ({accumulate} per optimizer step: nominal batch {t['nbs']})")
             + f", {total_steps} optimizer steps, {type(optimizer).__name__} lr {optimizer.param_groups[0]['initial_lr']:g}, "
               f"warm-up {warmup} steps, device {dev}"
             + (f"; per-epoch validation on the first {max_val} val images (CPU)" if 0 < max_val < len(val_set) else ""))
    try:
        result = fit(trained, optimizer, scheduler, train_loader, train_step, evaluate, spec=spec, run_dir=run_dir,
                     device=dev, generator=generator, epochs=int(t["epochs"]), ema=ema, amp=bool(t["amp"]),
                     grad_clip=float(t["grad_clip"]), max_bad_steps=int(t["max_bad_steps"]),
                     resume=resumed[0] if resumed else None,
                     after_epoch=plot_results if dist.is_main else None, accumulate=accumulate,
                     patience=int(t["patience"]), save_period=int(t["save_period"]))
        ddp.barrier(dist)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
        ddp.shutdown(dist)
    if not dist.is_main:
        return {"run_dir": None, "best": None, "last": None, "best_fitness": result["best_fitness"],
                "results": None, "table": None}
    final = final_evaluation(result["best"], root, dev, workers=int(t["workers"]), plots=run_dir)
    return {"run_dir": run_dir, "best": result["best"], "last": result["last"],
            "best_fitness": result["best_fitness"], "results": final.data, "table": final}


def final_evaluation(best: Path, data: str | Path, device: torch.device, workers: int = 0,
                     plots: Path | None = None):
    """``best.pt`` scored on the whole val split (what ``harvest eval srrnet`` prints); the evaluation
    plots into ``plots`` (the run folder)."""
    from harvest.srrnet.val import evaluate_srrnet

    return evaluate_srrnet(best, data, "val", device=str(device), workers=workers, plots=plots)
