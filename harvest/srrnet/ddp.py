"""Data order and multi-process training for ``train srrnet``: one code path for 1 or N processes.

``harvest train srrnet`` launched by ``torchrun --nproc_per_node N`` (the same command) finds
``WORLD_SIZE``/``RANK``/``LOCAL_RANK`` in the environment and trains with PyTorch DDP: one process
per GPU (NCCL), or per CPU process with gloo (used by the tests). Every process draws the same
permutation from the same seeded generator and takes its strided share (as
``torch.utils.data.DistributedSampler`` does, but drawing from the generator whose state the
checkpoint saves, so resume stays exact); only rank 0 validates and writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterator

import torch
from torch import nn
from torch.utils.data import Dataset, Sampler

from harvest.errors import HarvestError


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands: ``rank`` of ``world_size`` processes, ``local_rank`` on its host."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def dist_from_env() -> DistInfo:
    """Read torchrun's environment (single process when ``WORLD_SIZE`` is unset or 1)."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError:
        raise HarvestError("WORLD_SIZE, RANK and LOCAL_RANK must be integers (set by torchrun); "
                           "unset them to train in one process") from None
    return DistInfo(rank, world, local)


def init_distributed(info: DistInfo, device: torch.device) -> torch.device:
    """Join the process group (NCCL on CUDA, gloo on CPU); returns this process's device.

    On CUDA every process takes ``cuda:<local_rank>`` whatever ``--device`` said.
    """
    if not info.enabled:
        return device
    import torch.distributed as dist

    if device.type == "cuda":
        if info.local_rank >= torch.cuda.device_count():
            raise HarvestError(f"LOCAL_RANK {info.local_rank} but only {torch.cuda.device_count()} GPU(s); "
                               "start torchrun with --nproc_per_node <= the number of GPUs")
        device = torch.device("cuda", info.local_rank)
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return device


def barrier(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        dist.barrier()


def shutdown(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


class DDPView(nn.Module):
    """A DistributedDataParallel model that checkpoints like the plain one.

    ``forward`` goes through DDP (gradients are all-reduced); ``state_dict``/``load_state_dict``
    are those of the inner model (no ``module.`` prefix), so checkpoints, EMA and rollback in the
    shared loop see the same keys with 1 or N processes. ``inner`` is the plain model.
    """

    def __init__(self, model: nn.Module, device: torch.device):
        super().__init__()
        from torch.nn.parallel import DistributedDataParallel

        ids = [device.index] if device.type == "cuda" else None
        self.ddp = DistributedDataParallel(model, device_ids=ids)

    @property
    def inner(self) -> nn.Module:
        return self.ddp.module

    def forward(self, *args, **kwargs):
        return self.ddp(*args, **kwargs)

    def state_dict(self, *args, **kwargs):
        return self.inner.state_dict(*args, **kwargs)

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        return self.inner.load_state_dict(state_dict, strict=strict, assign=assign)


def unwrap(model: nn.Module) -> nn.Module:
    """The plain model inside a :class:`DDPView` (or the model itself)."""
    return model.inner if isinstance(model, DDPView) else model


class EpochSampler(Sampler):
    """Yields ``(epoch, index)`` pairs: a fresh permutation per epoch, this process's share of it.

    Args:
        num_items: dataset length. generator: the run's data-order generator (state in checkpoints).
        start_epoch: the epoch the first ``__iter__`` belongs to (a resumed run's epoch count).
        rank, world_size: the share: items ``rank, rank + world_size, …`` of the permutation,
            padded by wrapping around so every process gets ``ceil(num_items / world_size)``.

    The epoch travels with each index so augmentations (seeded by seed, epoch, index) are the same
    in worker processes, after a resume and on any rank.
    """

    def __init__(self, num_items: int, generator: torch.Generator, start_epoch: int = 0, rank: int = 0,
                 world_size: int = 1):
        self.num_items, self.generator = int(num_items), generator
        self.epoch, self.rank, self.world_size = int(start_epoch), int(rank), int(world_size)

    def __len__(self) -> int:
        return -(-self.num_items // self.world_size)

    def __iter__(self) -> Iterator[tuple[int, int]]:
        epoch = self.epoch
        self.epoch += 1
        order = torch.randperm(self.num_items, generator=self.generator).tolist()
        total = len(self) * self.world_size
        order = (order * (-(-total // max(len(order), 1))))[:total]
        for index in order[self.rank::self.world_size]:
            yield epoch, index


class EpochItems(Dataset):
    """Training items addressed by ``(epoch, index)``: sets the augmentation epoch per item and
    closes mosaic in the last ``close_mosaic`` of ``epochs`` epochs (YOLO's habit)."""

    def __init__(self, dataset, epochs: int, close_mosaic: int):
        self.dataset, self.epochs, self.close_mosaic = dataset, int(epochs), int(close_mosaic)
        self.open_cfg = dict(dataset.augment_cfg)
        self.closed_cfg = {**self.open_cfg, "mosaic": 0.0}

    def __len__(self) -> int:
        return len(self.dataset)

    def mosaic_closed(self, epoch: int) -> bool:
        return epoch >= self.epochs - self.close_mosaic

    def __getitem__(self, key: tuple[int, int]):
        epoch, index = key
        self.dataset.set_epoch(epoch)
        self.dataset.augment_cfg = self.closed_cfg if self.mosaic_closed(epoch) else self.open_cfg
        return self.dataset[index]
