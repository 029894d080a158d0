"""Device selection, read as ultralytics reads ``device=``: ``auto``, ``cpu``, ``mps``, ``cuda``,
``cuda:N``, a bare index ``N`` (= ``cuda:N``) or a list ``0,1``; refused in one line where the
device does not exist.

A list names several GPUs; one harvest process runs on one device, so a list is accepted under
``torchrun`` (which starts one process per GPU: DDP) and refused elsewhere with the torchrun
command to run instead (ultralytics launches that DDP run itself).
"""

from __future__ import annotations

import os
import re

import torch

from harvest.errors import HarvestError

SPELLINGS = "auto, cpu, mps, cuda, cuda:N, N or a list such as 0,1"


def _mps_available() -> bool:
    backend = getattr(torch.backends, "mps", None)
    return bool(backend is not None and backend.is_available())


def parse_cuda_indices(text: str) -> list[int] | None:
    """``"cuda"`` → [0], ``"cuda:1"`` / ``"1"`` → [1], ``"0,1"`` / ``"cuda:0,1"`` → [0, 1]; None when
    ``text`` names no CUDA device."""
    text = text.strip().lower().replace(" ", "")
    if text == "cuda":
        return [0]
    if text.startswith("cuda:"):
        text = text[len("cuda:"):]
    if re.fullmatch(r"\d+(,\d+)*,?", text):
        return [int(v) for v in text.strip(",").split(",")]
    return None


def select_device(spec: str | int | None = "cpu") -> torch.device:
    """Turn a ``--device`` string into a ``torch.device``.

    Args:
        spec: ``"auto"`` (the first GPU when CUDA is available, else the CPU; the choice is printed
            on stdout, as ultralytics users expect), ``"cpu"``, ``"mps"`` (Apple GPU), ``"cuda"``
            (device 0), ``"cuda:N"``, a bare index ``"N"`` or ``N``, a list ``"0,1"`` (under
            torchrun only), or None/"" (cpu).

    Raises:
        HarvestError: for an unknown spelling, a CUDA or MPS device on a machine without it, an
            index beyond the number of GPUs, or a list of GPUs outside torchrun.
    """
    text = str(spec if spec is not None else "cpu").strip().lower() or "cpu"
    if text == "cpu":
        return torch.device("cpu")
    if text == "auto":
        chosen = torch.device("cuda", 0) if torch.cuda.is_available() else torch.device("cpu")
        what = torch.cuda.get_device_name(0) if chosen.type == "cuda" else "no CUDA GPU found"
        print(f"device: auto -> {chosen} ({what})")  # stdout: stderr stays for warnings and the error line
        return chosen
    if text == "mps":
        if not _mps_available():
            raise HarvestError("device 'mps' requested but Apple's MPS backend is not available on this machine "
                               "(it needs an Apple-silicon Mac and a torch built with MPS); use --device cpu")
        return torch.device("mps")
    indices = parse_cuda_indices(text)
    if indices is None:
        raise HarvestError(f"unknown device '{spec}'; use {SPELLINGS}")
    if not torch.cuda.is_available():
        raise HarvestError(f"device '{spec}' requested but CUDA is not available on this machine; "
                           "use --device cpu")
    count = torch.cuda.device_count()
    missing = [i for i in indices if i >= count]
    if missing:
        raise HarvestError(f"device '{spec}' does not exist: this machine has {count} CUDA device(s) "
                           f"(cuda:0..cuda:{count - 1})")
    if len(set(indices)) > 1 and int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        listed = ",".join(str(i) for i in indices)
        raise HarvestError(f"--device {listed} names {len(set(indices))} GPUs; one harvest process uses one "
                           f"device, so train on several under torchrun: CUDA_VISIBLE_DEVICES={listed} torchrun "
                           f"--nproc_per_node {len(set(indices))} -m harvest.cli train ... (or pass one index)")
    return torch.device("cuda", indices[0])
