"""Inference precision: ``--dtype fp32|bf16|fp16`` and ``--half``, per device (issue 16).

    precision = resolve_precision("bf16", device=torch.device("cpu"))   # or half=True
    with precision.autocast():
        outputs = model(images)
    outputs = to_float(outputs)        # post-processing (decoding, NMS, masks) stays in float32

``--half`` means the device's fast half-precision type: float16 on a CUDA GPU, bfloat16 on the
CPU. Both run as ``torch.autocast``: convolutions and matrix products in the low precision (on a
CPU with ``avx512_bf16`` / AMX through oneDNN's bf16 kernels), weights kept in float32, so one
loaded model serves either precision. bfloat16 keeps float32's exponent range (no overflow, no
loss scaling) with 8 bits of mantissa: relative rounding of ~0.4 % per operation.

A CPU without native bf16 arithmetic (no ``avx512_bf16`` or ``amx_bf16``) would emulate it, slower
than float32: there the request falls back to float32 with a one-line warning on stderr saying
so (:func:`cpu_bf16_support`). float16 on the CPU is refused (no fast kernels on most CPUs; use bf16).
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from typing import Any

import torch

from harvest.errors import HarvestError

DTYPES = ("fp32", "bf16", "fp16")
TORCH_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}
# /proc/cpuinfo flags of the CPU's bf16 arithmetic: AVX-512 BF16 (dot products, Cooper Lake+) and
# AMX (tile matrix units with bf16, Sapphire Rapids+); amx_tile is the tile state itself
CPU_BF16_FLAGS = ("avx512_bf16", "amx_bf16", "amx_tile")


def _cpuinfo_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_bf16_support() -> dict[str, Any]:
    """What this CPU and torch offer for bf16 inference, JSON-ready.

    Keys: one per :data:`CPU_BF16_FLAGS` (from /proc/cpuinfo; False where it cannot be read),
    ``torch_cpu_capability`` (the SIMD level torch dispatches to, e.g. ``AVX512``), ``mkldnn``
    (oneDNN built in and usable), ``mkldnn_bf16`` (oneDNN's own check for bf16 kernels) and
    ``native_bf16`` (the verdict: oneDNN usable and avx512_bf16 or amx_bf16 present).
    """
    flags = _cpuinfo_flags()
    report: dict[str, Any] = {flag: flag in flags for flag in CPU_BF16_FLAGS}
    report["torch_cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    report["mkldnn"] = bool(torch.backends.mkldnn.is_available())
    try:
        report["mkldnn_bf16"] = bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        report["mkldnn_bf16"] = False
    report["native_bf16"] = cpu_has_native_bf16(report)
    return report


def cpu_has_native_bf16(report: dict[str, Any] | None = None) -> bool:
    """True when bf16 convolutions run on the CPU's own bf16 instructions (the condition under which
    bf16 is faster than float32 here); ``report`` as :func:`cpu_bf16_support` makes it."""
    if report is None:
        flags = _cpuinfo_flags()
        report = {flag: flag in flags for flag in CPU_BF16_FLAGS}
        report["mkldnn"] = bool(torch.backends.mkldnn.is_available())
    return bool(report["mkldnn"] and (report["avx512_bf16"] or report["amx_bf16"]))


def bf16_flags_line(report: dict[str, Any] | None = None) -> str:
    """One line for benchmark output: the flags and torch's view, e.g. ``cpu bf16: amx_tile yes, ...``."""
    report = report or cpu_bf16_support()
    parts = [f"{flag} {'yes' if report[flag] else 'no'}" for flag in CPU_BF16_FLAGS]
    parts += [f"torch CPU capability {report['torch_cpu_capability']}",
              f"oneDNN {'yes' if report['mkldnn'] else 'no'} (bf16 kernels {'yes' if report['mkldnn_bf16'] else 'no'})",
              f"native bf16: {'yes' if report['native_bf16'] else 'NO (bf16 falls back to fp32)'}"]
    return "cpu bf16: " + ", ".join(parts)


@dataclass(frozen=True)
class Precision:
    """The precision inference runs in on one device type.

    Attributes:
        name: ``fp32`` | ``bf16`` | ``fp16``. device_type: ``cpu`` | ``cuda``.
        fallback: why a requested low precision was replaced by fp32 (None when it was not).
    """

    name: str = "fp32"
    device_type: str = "cpu"
    fallback: str | None = None

    @property
    def dtype(self) -> torch.dtype:
        return TORCH_DTYPES[self.name]

    def autocast(self):
        """The context the forward pass runs in: ``torch.autocast`` for bf16/fp16, nothing for fp32."""
        if self.name == "fp32":
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device_type, dtype=self.dtype)


FP32 = Precision()


def resolve_precision(dtype: str | None = None, half: bool = False,
                      device: torch.device | str = "cpu", warn: bool = True) -> Precision:
    """The :class:`Precision` of ``--dtype`` / ``--half`` on ``device``.

    Args:
        dtype: ``fp32`` | ``bf16`` | ``fp16`` (also ``float32``, ``bfloat16``, ``float16``), or None.
        half: ``--half``: fp16 on CUDA, bf16 on the CPU (ignored when ``dtype`` is given and agrees;
            an error when it contradicts it).
        warn: print the fallback line to stderr when bf16 is not native on this CPU.

    Raises:
        HarvestError: an unknown dtype, fp16 on the CPU, ``--half`` with ``--dtype fp32``, or bf16
            on a GPU that has no bf16.
    """
    device_type = torch.device(device).type
    aliases = {"float32": "fp32", "fp32": "fp32", "bfloat16": "bf16", "bf16": "bf16", "float16": "fp16",
               "fp16": "fp16", "half": "fp16"}
    if dtype is not None and str(dtype).lower() not in aliases:
        raise HarvestError(f"unknown --dtype '{dtype}'; valid: {', '.join(DTYPES)}")
    name = aliases[str(dtype).lower()] if dtype is not None else None
    if half:
        if name == "fp32":
            raise HarvestError("--half contradicts --dtype fp32; give one of them")
        name = name or ("fp16" if device_type == "cuda" else "bf16")
    name = name or "fp32"
    if name == "fp16" and device_type == "cpu":
        raise HarvestError("--dtype fp16 is for a CUDA GPU; on the CPU use --dtype bf16 (or --half)")
    if name == "bf16" and device_type == "cuda" and not torch.cuda.is_bf16_supported():
        raise HarvestError("this GPU has no bf16; use --dtype fp16 (or --half)")
    if name == "bf16" and device_type == "cpu" and not cpu_has_native_bf16():
        message = ("this CPU has no bf16 arithmetic (neither avx512_bf16 nor amx_bf16 in /proc/cpuinfo, or "
                   "no oneDNN): bf16 would be emulated and slower than fp32, so inference runs in fp32")
        if warn:
            print(f"warning: {message}", file=sys.stderr)
        return Precision("fp32", device_type, fallback=message)
    return Precision(name, device_type)


def to_float(outputs: Any) -> Any:
    """Floating tensors of a model's outputs (a tensor, a dict or a tuple/list of them) as float32;
    others (int64 classes, anchor indices) unchanged."""
    if isinstance(outputs, torch.Tensor):
        return outputs.float() if outputs.is_floating_point() and outputs.dtype != torch.float32 else outputs
    if isinstance(outputs, dict):
        return {key: to_float(value) for key, value in outputs.items()}
    if isinstance(outputs, (tuple, list)):
        return type(outputs)(to_float(value) for value in outputs)
    return outputs
