"""Which model files may run code when loaded, told from their bytes, and the one check every loader calls.

| kind          | what it is                                   | safe from an untrusted source?                  |
|---------------|----------------------------------------------|-------------------------------------------------|
| ``checkpoint``| ``torch.save`` zip, read ``weights_only``    | yes: only tensors and primitives are unpickled  |
| ``onnx``      | an ONNX protobuf (ONNX Runtime)              | yes: a graph of operators, no code              |
| ``torchscript``| ``torch.jit`` archive (``code/``, ``constants.pkl``) | no: compiled TorchScript runs, ``__setstate__`` included |
| ``exported``  | ``torch.export`` archive (``.pt2``)          | no: its loader unpickles constants and rebuilds Python objects |
| ``aoti``      | AOTInductor package (``.aoti.pt2``)          | no: it holds a native shared library (``.so``) that is loaded |
| ``openvino``  | OpenVINO IR (``.xml`` + its ``.bin``)        | yes: a graph of operators and weights, no code (no extensions loaded) |

The kind comes from the zip's entry names (or, for ONNX, the first protobuf tag), never from the
file's name, and is read with :mod:`zipfile` alone: nothing of the file is unpickled, compiled or
loaded to decide. :func:`check_trust` is the gate every loader of a code-running format passes
before torch opens the file; the loaders themselves call it too, so no caller can skip it.

This module imports neither torch nor onnx (the runtime imports it to check command lines).
"""

from __future__ import annotations

import zipfile
from pathlib import Path, PurePosixPath

from harvest.errors import HarvestError

TRUST_FLAG = "--trust-code"
CODE_ON_LOAD = {
    "torchscript": "a TorchScript file (its compiled code runs when it is loaded)",
    "exported": "a torch.export .pt2 file (loading it unpickles Python objects, which can run code)",
    "aoti": "an AOTInductor .aoti.pt2 package (it holds native .so code that runs when it is loaded)",
}
TRUST_HELP = ("Allow model files that run code when loaded: TorchScript (.torchscript), torch.export (.pt2) "
              "and AOTInductor (.aoti.pt2, native code). Only for files you made or got from a source you "
              "trust; .pt checkpoints and ONNX files load safely without it.")


def _has(names: list[str], entry: str) -> bool:
    """True when some zip entry is ``entry`` or ``<folder>/entry``."""
    return any(n == entry or n.endswith("/" + entry) for n in names)


def zip_entries(path: str | Path) -> list[str] | None:
    """The entry names of the zip archive at ``path``; None when it is not a readable zip."""
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.namelist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError, NotImplementedError):
        return None


def kind_from_entries(names: list[str]) -> str:
    """``torchscript`` | ``aoti`` | ``exported`` | ``checkpoint`` | ``unknown`` from a zip's entry names.

    Every code-running sign is tested before the checkpoint's ``data.pkl`` (a TorchScript archive
    holds one too), so a file that looks like both is treated as the one that runs code.
    """
    if any("/code/" in n or n.startswith("code/") for n in names) or _has(names, "constants.pkl"):
        return "torchscript"
    if any("data/aotinductor/" in n for n in names):
        return "aoti"
    if (_has(names, "archive_format") or any(n.endswith("models/model.json") for n in names)
            or any("serialized_exported_program" in n for n in names)):
        return "exported"
    if _has(names, "data.pkl"):
        return "checkpoint"
    return "unknown"


def file_kind(path: str | Path) -> str:
    """``checkpoint`` | ``torchscript`` | ``exported`` | ``aoti`` | ``onnx`` | ``openvino`` | ``unknown``, from the
    file's bytes (see the module docstring)."""
    names = zip_entries(path)
    if names is not None:
        return kind_from_entries(names)
    try:
        with open(path, "rb") as fh:
            head = fh.read(2)
    except OSError:
        return "unknown"
    # ONNX ModelProto: field 1 (ir_version, varint) first, written as tag byte 0x08
    if head[:1] == b"\x08" and len(head) == 2:
        return "onnx"
    return "openvino" if _is_openvino_xml(path) else "unknown"


def _is_openvino_xml(path: str | Path) -> bool:
    """An OpenVINO IR ``.xml``: an XML document whose root element is ``<net``."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512).lstrip()
    except OSError:
        return False
    if head.startswith(b"<?xml"):
        end = head.find(b"?>")
        head = head[end + 2:].lstrip() if end >= 0 else b""
    return head.startswith(b"<net ")


def escaping_entry(names: list[str]) -> str | None:
    """The first zip entry that is absolute or climbs out of the archive's folder (``../``), or None."""
    for name in names:
        posix = PurePosixPath(name.replace("\\", "/"))
        if posix.is_absolute() or ".." in posix.parts:
            return name
    return None


def check_trust(path: str | Path, trust_code: bool, loader: str | None = None) -> str:
    """The file's kind, once it is allowed to load: the gate before torch opens ``path``.

    Args:
        path: the model file.
        trust_code: the user passed ``--trust-code`` (``trust_code=True`` in the API).
        loader: the format the caller is about to load it as (a code-running loader names its own
            format, so it refuses without trust even when the bytes look like nothing known).

    Raises:
        HarvestError: the file (or ``loader``) runs code when loaded and ``trust_code`` is False;
            or the archive has an entry outside its folder (refused even with trust: extracting it
            would write elsewhere).
    """
    path = Path(path)
    names = zip_entries(path)
    kind = kind_from_entries(names) if names is not None else file_kind(path)
    if names is not None:
        bad = escaping_entry(names)
        if bad is not None:
            raise HarvestError(f"refused: archive entry '{bad}' points outside the archive's folder (a path "
                               "traversal); this file was crafted or damaged — use a file you exported yourself",
                               path)
    runs_code = kind if kind in CODE_ON_LOAD else loader if loader in CODE_ON_LOAD else None
    if runs_code is not None and not trust_code:
        raise HarvestError(f"refused: this is {CODE_ON_LOAD[runs_code]}; load it only if you trust its source, "
                           f"with {TRUST_FLAG} — or pass the .pt checkpoint or an ONNX export, which load safely",
                           path)
    return kind
