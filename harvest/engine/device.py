"""Device selection: ``auto``, ``cpu``, ``cuda`` or ``cuda:N``, refused clearly where it does not exist."""

from __future__ import annotations

import re

import torch

from harvest.errors import HarvestError


def select_device(spec: str | None = "cpu") -> torch.device:
    """Turn a ``--device`` string into a ``torch.device``.

    Args:
        spec: ``"auto"`` (the first GPU when CUDA is available, else the CPU; the choice is printed
            on stdout, as ultralytics users expect), ``"cpu"``, ``"cuda"`` (device 0), ``"cuda:N"``,
            a bare index ``"N"``, or None/"" (cpu).

    Raises:
        HarvestError: for an unknown spelling, a CUDA device on a machine without CUDA, or an
            index beyond the number of GPUs.
    """
    text = (spec or "cpu").strip().lower()
    if text == "cpu":
        return torch.device("cpu")
    if text == "auto":
        chosen = torch.device("cuda", 0) if torch.cuda.is_available() else torch.device("cpu")
        what = torch.cuda.get_device_name(0) if chosen.type == "cuda" else "no CUDA GPU found"
        print(f"device: auto -> {chosen} ({what})")  # stdout: stderr stays for warnings and the error line
        return chosen
    if text.isdigit():
        text = f"cuda:{text}"
    match = re.fullmatch(r"cuda(?::(\d+))?", text)
    if match is None:
        raise HarvestError(f"unknown device '{spec}'; use auto, cpu, cuda or cuda:N")
    if not torch.cuda.is_available():
        raise HarvestError(f"device '{spec}' requested but CUDA is not available on this machine; "
                           "use --device cpu")
    index = int(match.group(1) or 0)
    count = torch.cuda.device_count()
    if index >= count:
        raise HarvestError(f"device '{spec}' does not exist: this machine has {count} CUDA device(s) "
                           f"(cuda:0..cuda:{count - 1})")
    return torch.device("cuda", index)
