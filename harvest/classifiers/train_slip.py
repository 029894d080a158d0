"""``harvest train slip``: SlipData CSV → windows → the paper's LSTM, through the shared epoch loop.

Run folder (``--out`` or ``runs/slip/exp*``): ``args.yaml``, ``results.csv``, ``weights/last.pt``,
``weights/best.pt`` (best validation macro-F1), ``results.png``, ``confusion_matrix.png``. The checkpoint's
``extra`` holds what inference needs besides the weights: the feature standardisation (mean, std),
the window/horizon/label rule, the split's sequence names and the window counts.
"""

from __future__ import annotations

import hashlib
import sys
import warnings
from pathlib import Path
from typing import Iterable, Iterator

import torch
from torch import nn

from harvest.datasets.slip import (CLASS_NAMES, NUM_CLASSES, SlipSplit, read_slip_csv, resolve_slip_csv,
                                   split_windows)
from harvest.engine.config import run_config
from harvest.errors import HarvestError

MODEL_NAME = "slip_lstm"
OPTIMIZERS = ("adam", "adamw", "sgd")


class WindowBatches:
    """Shuffled mini-batches of (standardised windows, labels), drawn from ``generator``.

    A plain iterable instead of a DataLoader: the data is a few thousand small tensors, and the
    order comes from one generator whose state the checkpoint saves (exact resume).

    Args:
        features: (N, window, 7) float32, already standardised.
        labels: (N,) int64.
        batch: windows per batch (the last batch may be smaller).
        generator: data-order RNG.
    """

    def __init__(self, features: torch.Tensor, labels: torch.Tensor, batch: int, generator: torch.Generator):
        self.features, self.labels, self.batch, self.generator = features, labels, batch, generator

    def __len__(self) -> int:
        return (len(self.labels) + self.batch - 1) // self.batch

    def __iter__(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        order = torch.randperm(len(self.labels), generator=self.generator)
        for start in range(0, len(order), self.batch):
            idx = order[start:start + self.batch]
            yield self.features[idx], self.labels[idx]


def data_fingerprint(path: Path) -> str:
    """Digest of the CSV's bytes: a resumed run must see exactly the same data."""
    from harvest.engine.run import fingerprint

    return fingerprint([("slipdata", hashlib.sha256(path.read_bytes()).hexdigest())])


def resolve_config(overrides: Iterable[str], *, epochs=None, batch=None, device=None, seed=None,
                   paper_protocol=None, base: dict | None = None) -> dict:
    """The run's config: ``base`` (a resumed run's config) or the defaults, then ``--set``, then options.

    Command-line options given explicitly (not None) win over ``--set``.
    """
    from harvest.engine.config import apply_overrides, load_config

    cfg = apply_overrides(base, overrides) if base is not None else load_config("slip", overrides)
    explicit = {"train.epochs": epochs, "train.batch": batch, "train.device": device, "train.seed": seed,
                "data.paper_protocol": paper_protocol}
    cfg = apply_overrides(cfg, [f"{k}={v}" for k, v in explicit.items() if v is not None], source="options")
    train = cfg["train"]
    if train["epochs"] < 1:
        raise HarvestError(f"--epochs must be at least 1, got {train['epochs']}")
    if train["batch"] < 1:
        raise HarvestError(f"--batch must be at least 1, got {train['batch']}")
    if train["optimizer"] not in OPTIMIZERS:
        raise HarvestError(f"train.optimizer '{train['optimizer']}' is unknown; use one of {', '.join(OPTIMIZERS)}")
    if train["lr"] <= 0:
        raise HarvestError(f"train.lr must be positive, got {train['lr']}")
    return cfg


def prepare_data(data: str | Path, cfg: dict) -> SlipSplit:
    """Read the CSV and build the split the config asks for (seeded by ``train.seed``)."""
    d = cfg["data"]
    # data warnings (frame gaps, the paper protocol's leak) become the CLI's "warning:" lines on stderr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sequences = read_slip_csv(data)
        split = split_windows(sequences, window=d["window"], horizon=d["horizon"], rule=d["label_rule"],
                              val_fraction=d["val_fraction"], seed=cfg["train"]["seed"],
                              oversample_train=d["oversample"], paper_protocol=d["paper_protocol"],
                              oversample_target=d["oversample_target"])
    for item in caught:
        print(f"warning: {item.message}", file=sys.stderr, flush=True)
    return split


def _tensors(split_part, mean, std) -> tuple[torch.Tensor, torch.Tensor]:
    from harvest.classifiers.slip import standardise

    return torch.from_numpy(standardise(split_part.features, mean, std)), torch.from_numpy(split_part.labels)


def _optimizer(model: nn.Module, train: dict) -> torch.optim.Optimizer:
    if train["optimizer"] == "adam":
        return torch.optim.Adam(model.parameters(), lr=train["lr"], weight_decay=train["weight_decay"])
    if train["optimizer"] == "adamw":
        return torch.optim.AdamW(model.parameters(), lr=train["lr"], weight_decay=train["weight_decay"])
    return torch.optim.SGD(model.parameters(), lr=train["lr"], momentum=train["momentum"],
                           weight_decay=train["weight_decay"])


def _init_weights(model: nn.Module, path: str | Path) -> None:
    from harvest.engine.checkpoint import load_state_dict_file

    state = load_state_dict_file(path)
    own = model.state_dict()
    wrong = [k for k, v in state.items() if k in own and tuple(v.shape) != tuple(own[k].shape)]
    missing = [k for k in own if k not in state]
    if wrong or missing:
        detail = f"shape mismatch for {wrong[0]}" if wrong else f"missing {missing[0]}"
        raise HarvestError(f"these weights do not fit the slip LSTM ({detail}); pass weights from "
                           "'harvest train slip'", path)
    model.load_state_dict({k: state[k] for k in own})


def train_slip(data: str | Path, *, out: str | Path | None = None, resume: str | Path | None = None,
               weights: str | Path | None = None, overrides: Iterable[str] = (), epochs: int | None = None,
               batch: int | None = None, device: str | None = None, seed: int | None = None,
               paper_protocol: bool | None = None, log=print) -> dict:
    """Train the slip LSTM on a SlipData CSV.

    Args:
        data: the SlipData CSV (or a folder holding ``slip.csv``).
        out: run folder (``runs/slip/exp*`` when None).
        resume: a run folder (or its ``weights/last.pt``) to continue (same data and settings, or
            refused), as for the other trainers.
        weights: initial weights (a slip checkpoint or state dict); refused with ``resume``.
        overrides: ``--set key=value`` items for ``configs/slip.yaml``.
        epochs, batch, device, seed, paper_protocol: command-line options (None = config value).
        log: where progress lines go.

    Returns:
        ``{"run_dir", "best", "last", "best_fitness", "counts", "metrics", "notes"}``; fitness is
        the validation macro-F1.
    """
    from harvest.engine.device import select_device
    from harvest.engine.loop import RunSpec, check_resume, fit
    from harvest.engine.metrics import classification_metrics
    from harvest.engine.plots import CONFUSION_PNG, plot_confusion, plot_results
    from harvest.engine.registry import build_model
    from harvest.engine.run import check_resume_weights, new_run_dir, read_results, resume_checkpoint, write_args
    from harvest.engine.schedule import build_scheduler
    from harvest.engine.seed import seed_everything

    data = Path(data)
    check_resume_weights(resume, weights)
    resume_ckpt, last = resume_checkpoint("slip", resume) if resume is not None else (None, None)
    cfg = resolve_config(overrides, epochs=epochs, batch=batch, device=device, seed=seed,
                         paper_protocol=paper_protocol, base=run_config(resume_ckpt) if resume_ckpt else None)
    train = cfg["train"]
    torch_device = select_device(train["device"])
    data = resolve_slip_csv(data)
    split = prepare_data(data, cfg)
    log(counts_table(split.counts).to_terminal())
    for note in split.notes:
        log(f"note: {note}")
    if len(split.val) == 0:
        raise HarvestError("the validation split has no windows; add sequences or lower data.val_fraction", data)

    spec = RunSpec(task="slip", model_name=MODEL_NAME, model_kwargs={}, names=list(CLASS_NAMES), config=cfg,
                   data_fingerprint=data_fingerprint(data),
                   extra={"mean": torch.from_numpy(split.mean), "std": torch.from_numpy(split.std),
                          "window": cfg["data"]["window"], "horizon": cfg["data"]["horizon"],
                          "label_rule": cfg["data"]["label_rule"], "paper_protocol": cfg["data"]["paper_protocol"],
                          "counts": {k: dict(v) for k, v in split.counts.items()},
                          "train_sequences": list(split.train_sequences),
                          "val_sequences": list(split.val_sequences)})
    if resume_ckpt is not None:
        check_resume(resume_ckpt, last, spec)
        run_dir = last.parent.parent
    else:
        run_dir = new_run_dir("slip", out)
        write_args(run_dir, cfg, extra={"data": str(data), "counts": spec.extra["counts"],
                                        "train_sequences": len(split.train_sequences),
                                        "val_sequences": len(split.val_sequences), "notes": split.notes})

    generator = seed_everything(train["seed"], train["deterministic"])
    model = build_model(MODEL_NAME).to(torch_device)
    if weights is not None:
        _init_weights(model, weights)
    x_train, y_train = _tensors(split.train, split.mean, split.std)
    x_val, y_val = _tensors(split.val, split.mean, split.std)
    loader = WindowBatches(x_train, y_train, train["batch"], generator)
    optimizer = _optimizer(model, train)
    steps_per_epoch = len(loader)
    scheduler = build_scheduler(optimizer, total_steps=train["epochs"] * steps_per_epoch,
                                warmup_steps=train["warmup_epochs"] * steps_per_epoch, kind=train["schedule"],
                                final_fraction=train["final_lr_fraction"])
    criterion = nn.CrossEntropyLoss(label_smoothing=train["label_smoothing"])

    def train_step(net, batch, dev):
        x, y = batch
        return {"loss": criterion(net(x.to(dev)), y.to(dev))}

    last_eval: dict = {}

    @torch.no_grad()
    def evaluate(net, dev):
        net.eval()
        preds = torch.cat([net(x_val[i:i + 1024].to(dev)).argmax(-1).cpu() for i in range(0, len(x_val), 1024)])
        m = classification_metrics(y_val.numpy(), preds.numpy(), NUM_CLASSES)
        last_eval.update(m)
        row = {"fitness": m["macro"]["F1"], "accuracy": m["accuracy"], "macro_F1": m["macro"]["F1"]}
        row.update({f"F1_{c}": m["per_class"][str(c)]["F1"] for c in range(NUM_CLASSES)})
        return row

    def after_epoch(run: Path) -> None:
        # matplotlib costs more than an epoch of this small LSTM: draw every 10th and the last epoch
        done = len(read_results(run))
        if done % 10 and done != train["epochs"]:
            return
        plot_results(run)
        if last_eval:
            plot_confusion(last_eval["confusion"], list(CLASS_NAMES), run / CONFUSION_PNG,
                           title="slip, validation windows (rows true, columns predicted)")

    result = fit(model, optimizer, scheduler, loader, train_step, evaluate, spec=spec, run_dir=run_dir,
                 device=torch_device, generator=generator, epochs=train["epochs"], grad_clip=train["grad_clip"],
                 max_bad_steps=train["max_bad_steps"], resume=resume_ckpt, after_epoch=after_epoch)
    return {"run_dir": run_dir, "best": result["best"], "last": result["last"],
            "best_fitness": result["best_fitness"], "counts": split.counts, "metrics": result["metrics"],
            "notes": split.notes}


def counts_table(counts: dict[str, dict[int, int]]):
    """Windows per class before/after oversampling, beside the paper's window counts."""
    from harvest.engine.tables import Table
    from harvest.reference import paper_tables

    paper = paper_tables()["slip_classifier"]["windows"]
    rows = [[f"{c} {CLASS_NAMES[c]}", paper[c], counts["all"][c], counts["train_before"][c],
             counts["train_after"][c], counts["val"][c]] for c in range(NUM_CLASSES)]
    rows.append(["total", sum(paper.values()), *(sum(counts[k].values()) for k in
                                                 ("all", "train_before", "train_after", "val"))])
    return Table("slip windows per class", ["class", "paper (all)", "all", "train", "train oversampled", "val"],
                 rows, data={"paper": {str(k): v for k, v in paper.items()},
                             "measured": {k: {str(c): n for c, n in v.items()} for k, v in counts.items()}})
