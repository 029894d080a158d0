"""Training the grasp classifier through the shared engine (``harvest train grasp``)."""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import DataLoader

from harvest.classifiers.eval_grasp import score_loader
from harvest.classifiers.grasp import MODEL_NAME, init_from_imagenet
from harvest.datasets.grasp import GRASP_NAMES, GraspDataset, balanced_sampler, load_split
from harvest.engine.run import check_resume_weights, file_fingerprint, options_to_overrides, resolve_run
from harvest.errors import HarvestError

# command-line options and the config keys they set
OPTION_KEYS = {"epochs": "train.epochs", "imgsz": "train.imgsz", "batch": "train.batch",
               "device": "train.device", "seed": "train.seed", "deterministic": "train.deterministic"}


def _validate(cfg: dict) -> None:
    t = cfg["train"]
    for key in ("epochs", "imgsz", "batch"):
        if t[key] < 1:
            raise HarvestError(f"train.{key} must be at least 1, got {t[key]}", "--set/options")
    if t["imgsz"] < 32:
        raise HarvestError(f"train.imgsz {t['imgsz']} is too small for MobileNetV3 (5 stride-2 stages); use >= 32",
                           "--set/options")
    if t["optimizer"] not in ("adamw", "rmsprop"):
        raise HarvestError(f"unknown train.optimizer '{t['optimizer']}'; use adamw or rmsprop", "--set/options")
    if not t["lr"] > 0:
        raise HarvestError(f"train.lr must be positive, got {t['lr']}", "--set/options")


def build_optimizer(model: nn.Module, cfg: dict) -> torch.optim.Optimizer:
    """AdamW, or RMSprop with torchvision's MobileNetV3 recipe constants; no decay on norms/biases."""
    t = cfg["train"]
    decay = [p for n, p in model.named_parameters() if p.ndim > 1]
    no_decay = [p for n, p in model.named_parameters() if p.ndim <= 1]
    groups = [{"params": decay, "weight_decay": t["weight_decay"]}, {"params": no_decay, "weight_decay": 0.0}]
    if t["optimizer"] == "rmsprop":
        return torch.optim.RMSprop(groups, lr=t["lr"], alpha=0.9, eps=0.0316, momentum=t["momentum"])
    return torch.optim.AdamW(groups, lr=t["lr"])


def train_grasp(data: str | Path | None, *, epochs: int | None = None, imgsz: int | None = None,
                batch: int | None = None, device: str | None = None, seed: int | None = None,
                deterministic: bool | None = None, out: str | Path | None = None,
                resume: str | Path | None = None, weights: str | Path | None = None,
                overrides=()) -> dict:
    """Train MobileNetV3-Small on GraspData ``data`` (train/ and val/ class folders).

    Options left None come from ``harvest/configs/grasp.yaml`` (or, on resume, from the run).
    ``resume``: a run folder (or its ``weights/last.pt``) to continue exactly; the run's
    config is used and anything given that differs is refused with the keys named.
    ``weights``: local ImageNet MobileNetV3-Small state dict to start from (head re-initialised).

    Returns:
        ``{"run_dir", "best", "last", "best_fitness", "metrics", "counts", "problems"}``.
    """
    from harvest.engine.batchnorm import recalibrate_batchnorm
    from harvest.engine.device import select_device
    from harvest.engine.ema import ModelEMA
    from harvest.engine.loop import RunSpec, check_resume, fit, warn
    from harvest.engine.plots import CONFUSION_PNG, plot_confusion, plot_results
    from harvest.engine.registry import build_model
    from harvest.engine.run import new_run_dir, write_args
    from harvest.engine.schedule import build_scheduler
    from harvest.engine.seed import seed_everything

    check_resume_weights(resume, weights)
    options = {"epochs": epochs, "imgsz": imgsz, "batch": batch, "device": device, "seed": seed,
               "deterministic": deterministic}
    cfg, root, resumed = resolve_run("grasp", data, options_to_overrides(options, OPTION_KEYS, overrides, "grasp"),
                                     resume, "GRASP_DIR")
    _validate(cfg)
    t = cfg["train"]
    dev = select_device(t["device"])
    train_split, val_split = load_split(root, "train"), load_split(root, "val")
    problems = train_split.problems + val_split.problems
    for problem in problems:
        warn(str(problem))
    missing = [GRASP_NAMES[c] for c, n in enumerate(train_split.counts()) if n == 0]
    if missing:
        raise HarvestError(f"train/ has no usable image of class(es) {', '.join(missing)}; every class needs "
                           "examples", root / "train")
    fingerprint = file_fingerprint(root, train_split.files + val_split.files,
                                   train_split.labels + val_split.labels)
    model_kwargs = {"num_classes": len(GRASP_NAMES), "dropout": float(cfg["model"]["dropout"]),
                    "bn_momentum": float(cfg["model"]["bn_momentum"])}
    spec = RunSpec(task="grasp", model_name=cfg["model"]["name"], model_kwargs=model_kwargs,
                   names=list(GRASP_NAMES), config=cfg, data_fingerprint=fingerprint,
                   extra={"data": str(root.resolve())})
    if resumed is not None:
        check_resume(resumed[0], resumed[1], spec)

    generator = seed_everything(int(t["seed"]), deterministic=bool(t["deterministic"]))
    model = build_model(spec.model_name, **model_kwargs)
    if weights is not None:
        fresh = init_from_imagenet(model, weights)
        warn(f"initialised from {weights}; re-initialised {len(fresh)} tensors (the class layer)")
    model = model.to(dev)
    # the run folder is made only once every input has been accepted
    if resumed is not None:
        run_dir = resumed[1].parent.parent
    else:
        run_dir = new_run_dir("grasp", out=out)
        write_args(run_dir, cfg, {"data": str(root.resolve()), "weights": str(weights) if weights else None})

    aug = dict(cfg["augment"])
    cache = bool(aug.pop("cache"))
    train_set = GraspDataset(train_split, t["imgsz"], augment_cfg=aug, cache=cache)
    val_set = GraspDataset(val_split, t["imgsz"], augment_cfg=None, cache=cache)
    sampler = balanced_sampler(train_split.labels, generator) if t["balanced_sampling"] else None
    train_loader = DataLoader(train_set, batch_size=t["batch"], shuffle=sampler is None, sampler=sampler,
                              generator=generator, num_workers=t["workers"], drop_last=len(train_set) > t["batch"],
                              persistent_workers=False)
    # a fixed generator for the val loader: its iterator must not draw from the global RNG stream
    val_loader = DataLoader(val_set, batch_size=max(t["batch"], 64), shuffle=False, num_workers=t["workers"],
                            generator=torch.Generator().manual_seed(0))

    optimizer = build_optimizer(model, cfg)
    steps_per_epoch = len(train_loader)
    scheduler = build_scheduler(optimizer, total_steps=t["epochs"] * steps_per_epoch,
                                warmup_steps=int(math.ceil(t["warmup_epochs"] * steps_per_epoch)),
                                kind=t["schedule"], final_fraction=t["final_lr_fraction"])
    ema = ModelEMA(model, decay=t["ema_decay"], tau=t["ema_tau"]) if t["ema"] else None
    criterion = nn.CrossEntropyLoss(label_smoothing=t["label_smoothing"])

    def train_step(net, batch, device):
        images, labels = batch
        return {"loss": criterion(net(images.to(device)), labels.to(device))}

    # precise BN: the un-augmented training frames, in a fixed order (draws no random numbers)
    calib_loader = DataLoader(GraspDataset(train_split, t["imgsz"], augment_cfg=None, cache=cache),
                              batch_size=t["batch"], shuffle=False, num_workers=t["workers"])

    def evaluate(net, device):
        recalibrate_batchnorm(net, calib_loader, device, int(t["precise_bn"]))
        m = score_loader(net, val_loader, device)
        return {"fitness": m["accuracy"], "accuracy": m["accuracy"], "macro_F1": m["macro"]["F1"]}

    result = fit(model, optimizer, scheduler, train_loader, train_step, evaluate, spec=spec, run_dir=run_dir,
                 device=dev, generator=generator, epochs=t["epochs"], ema=ema, amp=t["amp"],
                 grad_clip=t["grad_clip"], max_bad_steps=t["max_bad_steps"],
                 resume=resumed[0] if resumed else None, after_epoch=plot_results)

    # the confusion matrix of the best checkpoint, as the eval command would draw it
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

    best = build_from_checkpoint(load_checkpoint(result["best"]), result["best"]).to(dev)
    measured = score_loader(best, val_loader, dev)
    plot_confusion(measured["confusion"], GRASP_NAMES, run_dir / CONFUSION_PNG)
    return {"run_dir": run_dir, "best": result["best"], "last": result["last"],
            "best_fitness": result["best_fitness"], "metrics": measured,
            "counts": {"train": train_split.counts(), "val": val_split.counts()}, "problems": len(problems)}
