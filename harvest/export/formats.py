"""The file formats of ``harvest export`` and one loader that recognises any of them by its content.

| format          | file             | loads with (no harvest import)                | ``meta.json`` lives in     |
|-----------------|------------------|-----------------------------------------------|----------------------------|
| ``torchscript`` | ``.torchscript`` | ``torch.jit.load`` (deprecated by torch 2.14) | a TorchScript extra file   |
| ``exported``    | ``.pt2``         | ``torch.export.load(path).module()``          | an extra file of the archive |
| ``aoti``        | ``.aoti.pt2``    | ``torch._inductor.aoti_load_package(path)``   | ``get_metadata()``         |
| ``onnx``        | ``.onnx``        | ``onnxruntime.InferenceSession``              | ``metadata_props``         |

``exported`` is a ``torch.export`` ExportedProgram, the format PyTorch keeps after TorchScript.
``aoti`` is the same program compiled ahead of time by AOTInductor into a shared library for the
CPU it was exported on (C++ kernels built with the machine's gcc; the wrapper loads it without
Python compilation). Both are traced with a free batch dimension (``torch.export.Dim``) where the
model allows it; the input's spatial size is fixed, as the anchor grid is.

The AOTInductor kernels are generated for the torch thread count at export time (inductor writes
``#pragma omp parallel num_threads(N)`` with that N): export on the robot's thread budget
(``torch.set_num_threads`` / ``--threads``); ``meta.json`` records it as ``compiled_threads``.

:func:`file_kind` (:mod:`harvest.engine.trust`) tells the formats apart by their bytes, not their
names: a TorchScript archive holds ``code/`` and ``constants.pkl``, an ExportedProgram archive
``archive_format`` and ``models/model.json``, an AOTInductor package ``data/aotinductor/``, a
harvest checkpoint ``data.pkl``, an ONNX file is a protobuf (not a zip) whose first field is the IR
version. :func:`load_exported_file` returns any exported file as one callable (torch tensor in,
tuple of torch tensors out) with its metadata.

Trust: TorchScript, ``.pt2`` and ``.aoti.pt2`` files run code when loaded, so every loader here
takes ``trust_code`` and refuses them without it (:func:`harvest.engine.trust.check_trust`, called
before torch opens the file); ONNX loads from anywhere.
"""

from __future__ import annotations

import contextlib
import copy
import json
import tempfile
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import torch

from harvest.engine.durable import durable_file, durable_path
from harvest.engine.trust import check_trust, file_kind
from harvest.errors import HarvestError
from harvest.export.files import (EXTRA_HINT, _as_list, _require_onnx, load_onnx, load_torchscript, relative_error,
                                  write_onnx, write_torchscript)
from harvest.export.metadata import META_FILE, dumps
from harvest.export.wrappers import example_input

FORMATS = ("torchscript", "exported", "aoti", "onnx", "openvino")
SUFFIX = {"torchscript": ".torchscript", "exported": ".pt2", "aoti": ".aoti.pt2", "onnx": ".onnx",
          "openvino": ".xml"}
ONNX_EXPORTERS = ("dynamo", "legacy")  # torch.onnx.export(dynamo=True) | the TorchScript-based exporter
DYNAMO_OPSET = 18  # the dynamo exporter's own minimum; ONNX Runtime >= 1.14 runs it
MAX_BATCH = 1024   # upper bound of the exported batch dimension (any bound works; torch.export wants one)
KINDS = ("checkpoint", *FORMATS)

# torch 2.14 warns on every torch.jit.load/save/trace/script: "`torch.jit.load` is deprecated. Please
# switch to `torch.export`". We keep TorchScript as a format the user asked for, so our own calls
# filter exactly that notice (nothing else): see the README on what the deprecation means.


# ------------------------------------------------------------------------------- replacing a file

def stored_meta(path: str | Path) -> dict | None:
    """The ``meta.json`` an existing exported file carries, read without loading the model (zip
    entries or the ONNX protobuf only: nothing is unpickled or run); None when there is none."""
    import zipfile

    from harvest.engine.trust import zip_entries

    path = Path(path)
    names = zip_entries(path)
    texts = []
    try:
        if names is not None:
            with zipfile.ZipFile(path) as archive:
                for name in names:
                    if name.endswith("/extra/" + META_FILE):
                        texts.append(archive.read(name).decode("utf-8"))
                    elif name.endswith("wrapper_metadata.json"):  # AOTInductor: the package metadata
                        texts.append(json.loads(archive.read(name)).get(META_FILE, ""))
        elif file_kind(path) == "openvino":
            from harvest.export.openvino import stored_meta as openvino_meta

            return openvino_meta(path)
        elif file_kind(path) == "onnx":
            import onnx

            proto = onnx.load(str(path), load_external_data=False)
            texts += [p.value for p in proto.metadata_props if p.key == META_FILE]
    except Exception:  # noqa: BLE001 - an unreadable file is simply not a previous export
        return None
    for text in texts:
        try:
            meta = json.loads(text)
        except (json.JSONDecodeError, TypeError):
            continue
        if isinstance(meta, dict):
            return meta
    return None


def check_replace(path: Path, meta: dict, overwrite: bool) -> None:
    """Refuse to replace an existing ``path`` that is not an earlier export of the same model
    (same ``format``, ``task``, ``model`` and source checkpoint name) unless ``overwrite``."""
    if overwrite or not path.exists():
        return
    old = stored_meta(path) if path.is_file() else None
    same = old is not None and all(old.get(k) == meta.get(k) for k in ("format", "task", "model", "source"))
    if not same:
        raise HarvestError("--out exists and is not an earlier export of this model; refusing to replace it — "
                           "choose another --out, or pass --overwrite", path)


# ---------------------------------------------------------------------------------------- writing

@contextlib.contextmanager
def _quiet_export() -> Iterator[None]:
    """torch.export's notes that are not the user's concern: nn.LSTM assigns its flat weight list
    during tracing (harmless: the weights are parameters), archive notes on tensor groups, and the
    C++ extension builder's "No CUDA runtime is found" (we compile for the CPU)."""
    import logging

    builder = logging.getLogger("torch.utils.cpp_extension")
    level = builder.level
    builder.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"The tensor attributes .* were assigned during export")
            warnings.filterwarnings("ignore", message=r"No complete tensor found in the group")
            yield
    finally:
        builder.setLevel(level)


def export_program(module: torch.nn.Module, example: torch.Tensor):
    """``torch.export`` of ``module`` with a free batch dimension where the model allows it.

    Args:
        module: the eval-mode export module. example: an input with batch ≥ 2 (torch.export
            specialises a batch of 1 to a constant).

    Returns:
        (ExportedProgram, dynamic): ``dynamic`` False when the batch had to be fixed to ``example``'s.
    """
    batch = torch.export.Dim("batch", min=1, max=MAX_BATCH)
    with _quiet_export(), torch.no_grad():
        try:
            return torch.export.export(module, (example,), dynamic_shapes=({0: batch},), strict=False), True
        except torch._dynamo.exc.UserError:  # the model specialises the batch (a constraint violation)
            return torch.export.export(module, (example,), strict=False), False


def write_exported(program, meta_text: str, path: Path) -> None:
    """``torch.export.save`` of ``program`` with ``meta.json`` as an extra file (durable)."""
    with _quiet_export(), durable_file(path) as fh:
        torch.export.save(program, fh, extra_files={META_FILE: meta_text})


def write_aoti(program, meta_text: str, path: Path) -> None:
    """AOTInductor package of ``program`` for this CPU with ``meta.json`` in its metadata (durable).

    Raises:
        HarvestError: the C++ toolchain failed (no compiler, or a compile error).
    """
    from torch._dynamo.exc import BackendCompilerFailed
    from torch._inductor.exc import CppCompileError, InvalidCxxCompiler

    configs = {"aot_inductor.metadata": {META_FILE: meta_text}}
    try:
        with _quiet_export(), durable_file(path) as fh:
            torch._inductor.aoti_compile_and_package(program, package_path=fh, inductor_configs=configs)
    except (CppCompileError, InvalidCxxCompiler, BackendCompilerFailed) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"AOTInductor could not compile the model ({first[:200]}); it needs a C++ compiler "
                           "(gcc or clang) on PATH — or export with --format exported", path) from None


def write_onnx_dynamo(program, input_name: str, output_names: list[str], meta: dict, path: Path) -> None:
    """ONNX through the dynamo exporter (``torch.onnx.export(..., dynamo=True)``, onnxscript) from
    an ExportedProgram (its dynamic batch carries over), ``meta.json`` in ``metadata_props`` (durable).

    Raises:
        HarvestError: onnx, onnxruntime or onnxscript missing.
    """
    from harvest.export.onnx_rewrite import rewrite_exported

    onnx, _ = _require_onnx()
    try:
        import onnxscript  # noqa: F401
    except ImportError:
        raise HarvestError(f"the dynamo ONNX exporter needs onnxscript: {EXTRA_HINT} "
                           "(or --onnx-exporter legacy)") from None
    with _quiet_export(), warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)  # onnxscript's notes on its own API
        onnx_program = torch.onnx.export(program, (), None, dynamo=True, opset_version=DYNAMO_OPSET,
                                         input_names=[input_name], output_names=output_names,
                                         verbose=False, optimize=True)
    proto = onnx_program.model_proto
    rewrite_exported(proto)  # phase interleave as one op, OpenCV-safe HardSigmoid (onnx_rewrite.py)
    entry = proto.metadata_props.add()
    entry.key, entry.value = META_FILE, dumps(meta)
    proto.producer_name = "harvest"
    onnx.checker.check_model(proto)
    with durable_path(path) as tmp:
        onnx.save(proto, str(tmp))


# ---------------------------------------------------------------------------------------- loading

def _tuple(out) -> tuple:
    return tuple(out) if isinstance(out, (tuple, list)) else (out,)


class OnnxRunner:
    """An ONNX Runtime session as a torch callable: (B, ...) float32 tensor → tuple of tensors."""

    def __init__(self, session):
        self.session = session
        self.input_name = session.get_inputs()[0].name

    def eval(self) -> "OnnxRunner":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        feed = {self.input_name: np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)}
        return tuple(torch.from_numpy(np.asarray(a)) for a in self.session.run(None, feed))


class ProgramRunner:
    """An ExportedProgram's module or an AOTInductor model as a callable returning a tuple.

    ``eval()`` is a no-op: both are inference graphs already (an exported module refuses ``eval()``)."""

    def __init__(self, module: Callable):
        self.module = module

    def eval(self) -> "ProgramRunner":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return _tuple(self.module(x))


@dataclass
class ExportedFile:
    """An exported model loaded for inference on the CPU.

    Attributes:
        kind: ``torchscript`` | ``exported`` | ``aoti`` | ``onnx``. module: torch tensor in → tuple
        of torch tensors out (named by ``meta["outputs"]``). meta: the ``meta.json`` payload. path.
    """

    kind: str
    module: Any
    meta: dict
    path: Path

    def eval(self) -> "ExportedFile":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with torch.no_grad():
            return _tuple(self.module(x))

    def numpy(self, x: torch.Tensor) -> list[np.ndarray]:
        return [t.numpy() for t in self(x)]


def load_exported_program(path: str | Path, trust_code: bool = False) -> tuple[ProgramRunner, dict]:
    """(runner, metadata) of a ``.pt2`` ExportedProgram (``torch.export.load``); it can run code when
    loaded, so only with ``trust_code`` (:func:`harvest.engine.trust.check_trust`)."""
    check_trust(path, trust_code, loader="exported")
    extra = {META_FILE: ""}
    with _quiet_export():
        program = torch.export.load(str(path), extra_files=extra)
    return ProgramRunner(program.module()), json.loads(extra[META_FILE])


def load_aoti(path: str | Path, trust_code: bool = False) -> tuple[ProgramRunner, dict]:
    """(runner, metadata) of an AOTInductor package (``torch._inductor.aoti_load_package``); it loads
    native code, so only with ``trust_code`` (:func:`harvest.engine.trust.check_trust`)."""
    check_trust(path, trust_code, loader="aoti")
    model = torch._inductor.aoti_load_package(str(path))
    return ProgramRunner(model), json.loads(model.get_metadata()[META_FILE])


def load_exported_file(path: str | Path, threads: int | None = None, allow_spinning: bool | None = None,
                       trust_code: bool = False) -> ExportedFile:
    """Any file written by ``harvest export``, recognised by its content (:func:`file_kind`).

    Args:
        threads, allow_spinning: ONNX Runtime session options (see :func:`harvest.export.files.load_onnx`).
        trust_code: allow the formats that run code when loaded (TorchScript, .pt2, .aoti.pt2).

    Raises:
        HarvestError: a code-running format without ``trust_code``, not an exported file (a
            checkpoint, or something else), or no readable ``meta.json``.
    """
    from harvest.export.openvino import load_openvino

    path = Path(path)
    kind = check_trust(path, trust_code)
    if kind not in FORMATS:
        what = "a training checkpoint" if kind == "checkpoint" else "not a file harvest export writes"
        raise HarvestError(f"this is {what} ({kind}); expected a TorchScript, ExportedProgram (.pt2), "
                           "AOTInductor (.aoti.pt2), ONNX or OpenVINO (.xml) file from 'harvest export'", path)
    loaders = {"torchscript": lambda p: load_torchscript(p, trust_code=trust_code),
               "exported": lambda p: load_exported_program(p, trust_code=trust_code),
               "aoti": lambda p: load_aoti(p, trust_code=trust_code),
               "onnx": lambda p: load_onnx(p, threads=threads, allow_spinning=allow_spinning),
               "openvino": lambda p: load_openvino(p, threads=threads)}
    try:
        handle, meta = loaders[kind](path)
    except json.JSONDecodeError as exc:
        raise HarvestError(f"this {kind} file has no readable meta.json ({exc.msg}); it was not written by "
                           "'harvest export' — re-export it", path) from None
    except (RuntimeError, KeyError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"cannot load this {kind} file ({first[:200]}); re-export it with 'harvest export'",
                           path) from None
    if not isinstance(meta, dict):
        raise HarvestError(f"this {kind} file's meta.json is a {type(meta).__name__}, not an object; "
                           "re-export it with 'harvest export'", path)
    module = OnnxRunner(handle) if kind == "onnx" else handle
    return ExportedFile(kind, module, meta, path)


def write_program_format(fmt: str, module: torch.nn.Module, example: torch.Tensor, meta: dict, path: Path) -> None:
    """Write ``fmt`` (``exported`` | ``aoti`` | ``onnx`` through dynamo) from one ``torch.export`` trace.

    Args:
        example: a batch of ≥ 2 inputs to trace with. meta: the ``meta.json`` payload; gains
            ``input.fixed_batch`` when the batch could not be left free and, for ``aoti``,
            ``compiled_threads``.
    """
    program, dynamic = export_program(module, example)
    if not dynamic:
        meta["input"]["fixed_batch"] = int(example.shape[0])
    if fmt == "exported":
        write_exported(program, dumps(meta), path)
    elif fmt == "aoti":
        meta["compiled_threads"] = int(torch.get_num_threads())
        write_aoti(program, dumps(meta), path)
    elif fmt == "onnx":
        write_onnx_dynamo(program, meta["input"]["name"], list(module.output_names), meta, path)
    else:
        raise ValueError(f"not a torch.export-based format: {fmt}")


def _example(task: str, imgsz: int | None, window: int, batch: int, seed: int) -> torch.Tensor:
    return example_input(task, imgsz or 0, batch=batch, window=window, seed=seed)


def check_parity(module: torch.nn.Module, path: Path, fmt: str, x: torch.Tensor) -> dict[str, float]:
    """Relative error per output of the file at ``path`` against ``module`` on input ``x``."""
    with torch.no_grad():
        eager = _as_list(module(x))
    exported = load_exported_file(path, trust_code=True).numpy(x)  # the file this export just wrote
    if len(exported) != len(eager):
        raise RuntimeError(f"{path} returns {len(exported)} outputs, the eager model {len(eager)}")
    if hasattr(module, "align_rows"):  # end-to-end SRR-Net: match detections by (anchor, class) first
        exported, eager = module.align_rows(exported, eager)
    return {name: relative_error(a, b) for name, a, b in zip(module.output_names, exported, eager)}


def write_file(fmt: str, module: torch.nn.Module, task: str, imgsz: int | None, window: int, meta: dict,
               path: Path, onnx_exporter: str = "dynamo") -> None:
    """Write ``module`` as ``fmt`` to ``path`` (TorchScript traced on a batch of 1, the
    ``torch.export`` formats on a batch of 2, so their batch stays free)."""
    if fmt == "openvino":  # from this module's ONNX graph (harvest/export/openvino.py)
        from harvest.export.openvino import write_openvino

        with tempfile.TemporaryDirectory(prefix="harvest-openvino-") as tmp:
            write_openvino(lambda onnx_path: write_file("onnx", module, task, imgsz, window, copy.deepcopy(meta),
                                                        onnx_path, onnx_exporter), meta, path, Path(tmp))
    elif fmt == "torchscript":
        write_torchscript(module, _example(task, imgsz, window, batch=1, seed=0), dumps(meta), path)
    elif fmt == "onnx" and onnx_exporter == "legacy":
        write_onnx(module, _example(task, imgsz, window, batch=1, seed=0), meta, path)
    else:
        write_program_format(fmt, module, _example(task, imgsz, window, batch=2, seed=0), meta, path)
