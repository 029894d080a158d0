"""Binary fixtures of the hostile-input corpus, made at test time (nothing big is committed).

Each fixture is a function ``fixture(case_dir, tmp, **args)`` that writes into ``case_dir`` (a
writable copy of the case's folder); ``tmp`` is the test's temporary root, where a malicious file
would plant its marker if it ever ran. ``cases.yaml`` names fixtures by their key in ``FIXTURES``:

    make:
      - yolo_base                                   # no arguments
      - {fixture: truncated, path: images/train/a.jpg}

Fixtures never overwrite a file the case folder already holds, so a case's committed text file
(a bad label, a broken YAML) wins over the base dataset around it.
"""

from __future__ import annotations

import os
import pickle
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

SIZE = 64  # pixels; every generated image is SIZE x SIZE
TRIANGLE = "0.1 0.1 0.6 0.1 0.3 0.6"  # a valid normalised polygon
MARKER = "PWNED"  # a malicious payload would create tmp/PWNED


def _write_new(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        path.write_bytes(data)


def encoded(suffix: str, seed: int = 0) -> bytes:
    """A SIZE x SIZE image with a filled circle, encoded as ``suffix`` ('.png' or '.jpg')."""
    rng = np.random.default_rng(seed)
    image = np.full((SIZE, SIZE, 3), 40, np.uint8)
    colour = tuple(int(c) for c in rng.integers(60, 255, 3))
    cv2.circle(image, (SIZE // 2, SIZE // 2), SIZE // 4, colour, -1)
    ok, buf = cv2.imencode(suffix, image)
    assert ok, suffix
    return buf.tobytes()


# -- datasets around the hostile file -----------------------------------------------------------


def yolo_base(case_dir: Path, tmp: Path, suffix: str = ".png") -> None:
    """A two-image FaultData set (data.yaml, images/{train,val}/, labels/{train,val}/)."""
    for split, stem in (("train", "a"), ("val", "b")):
        _write_new(case_dir / "images" / split / f"{stem}{suffix}", encoded(suffix))
        _write_new(case_dir / "labels" / split / f"{stem}.txt", f"0 0.5 {TRIANGLE}\n".encode())
    _write_new(case_dir / "data.yaml", b"path: .\ntrain: images/train\nval: images/val\n"
                                       b"names:\n  0: strawberry\n  1: hand\n")


def grasp_base(case_dir: Path, tmp: Path) -> None:
    """A GraspData folder with one image per class and split."""
    for split in ("train", "val"):
        for k, folder in enumerate(("0_ripe", "1_empty", "2_unripe")):
            _write_new(case_dir / split / folder / f"{split}{k}.png", encoded(".png", k))


def labelme_image(case_dir: Path, tmp: Path, path: str = "a.png") -> None:
    """The image a Labelme JSON next to it points at."""
    _write_new(case_dir / path, encoded(".png"))


def instance_png(case_dir: Path, tmp: Path, path: str, width: int = SIZE, height: int = SIZE,
                 instance_id: int = 5) -> None:
    """An instance-ID label PNG (StrawDI style): a disk of pixel value ``instance_id`` on 0."""
    ids = np.zeros((height, width), np.uint8)
    cv2.circle(ids, (width // 2, height // 2), min(width, height) // 4, int(instance_id), -1)
    ok, buf = cv2.imencode(".png", ids)
    assert ok
    _write_new(case_dir / path, buf.tobytes())


# -- hostile images -----------------------------------------------------------------------------


def truncated(case_dir: Path, tmp: Path, path: str) -> None:
    """A valid image cut to half its bytes (no end marker)."""
    data = encoded(Path(path).suffix)
    _write_new(case_dir / path, data[: len(data) // 2])


def zero_bytes(case_dir: Path, tmp: Path, path: str) -> None:
    _write_new(case_dir / path, b"")


def text_file(case_dir: Path, tmp: Path, path: str, text: str = "this is not an image\n",
              encoding: str = "utf-8") -> None:
    """``text`` as bytes in ``encoding`` (latin-1 gives bytes that are not valid UTF-8)."""
    _write_new(case_dir / path, text.encode(encoding))


def long_line(case_dir: Path, tmp: Path, path: str, head: str, cell: int = 200_000, tail: str = "") -> None:
    """A text file ``head`` + a ``cell``-character number + ``tail`` (beyond csv's field size limit)."""
    _write_new(case_dir / path, (head + "1" * cell + tail).encode())


def symlink(case_dir: Path, tmp: Path, path: str, to: str = "/dev/zero") -> None:
    """``path`` as a symbolic link to ``to`` (a device that never ends when read)."""
    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(to, target)


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def png_bomb(case_dir: Path, tmp: Path, path: str, width: int = 100_000, height: int = 100_000) -> None:
    """A 100-byte PNG whose header claims width x height pixels (10^10: a decompression bomb)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 64)
    _write_new(case_dir / path, b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat)
               + _png_chunk(b"IEND", b""))


def jpeg_bomb(case_dir: Path, tmp: Path, path: str) -> None:
    """A JPEG whose frame header (SOF0) claims 65535 x 65535 pixels."""
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, 65535, 65535, 1) + b"\x01\x11\x00"
    _write_new(case_dir / path, b"\xff\xd8" + sof + b"\x00" * 32 + b"\xff\xd9")


# -- hostile checkpoints ------------------------------------------------------------------------


class _RunsCommand:
    """Unpickling this object calls ``os.system(command)``: what a weights_only loader must refuse."""

    def __init__(self, command: str):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def malicious_pickle(case_dir: Path, tmp: Path, path: str, container: str = "torch") -> None:
    """A checkpoint whose unpickling would run ``touch tmp/PWNED``.

    ``container``: "torch" (torch.save's zip archive around the pickle) or "raw" (a bare pickle,
    the legacy format torch.load also reads).
    """
    payload = {"format": "harvest-checkpoint", "state_dict": _RunsCommand(f"touch {tmp / MARKER}")}
    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    if container == "raw":
        target.write_bytes(pickle.dumps(payload, protocol=2))
    else:
        import torch

        torch.save(payload, target)


def checkpoint(case_dir: Path, tmp: Path, path: str, task: str = "grasp", model: str = "grasp_mobilenet_v3_small",
               num_classes: int | None = 3, format: str = "harvest-checkpoint", format_version: int = 1,
               weights: str = "tiny", cut: float | None = None, drop: tuple = (), model_kwargs=None) -> None:
    """A harvest-format checkpoint dict with the given facts.

    ``model_kwargs``: stored as given instead of ``{"num_classes": num_classes}`` (any YAML value).
    ``weights``: "tiny" (one made-up tensor), "model" (the registry model's real weights) or "none".
    ``cut``: keep only this share of the file's bytes (a truncated write). ``drop``: keys to leave out.
    """
    import torch

    kwargs = {} if num_classes is None else {"num_classes": num_classes}
    if weights == "model":
        from harvest.engine.registry import build_model

        tensors = build_model(model, **kwargs).state_dict()
    else:
        tensors = {"features.0.weight": torch.zeros(2, 2)} if weights == "tiny" else {}
    obj = {"format": format, "format_version": format_version, "task": task, "model": model,
           "model_kwargs": kwargs if model_kwargs is None else model_kwargs, "names": ["ripe", "empty", "unripe"], "state_dict": tensors,
           "ema": None, "config": {"train": {"imgsz": 32}}, "extra": {}}
    for key in drop:
        obj.pop(key)
    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    torch.save(obj, target)
    if cut is not None:
        data = target.read_bytes()
        target.write_bytes(data[: int(len(data) * cut)])


def state_dict(case_dir: Path, tmp: Path, path: str) -> None:
    """A plain state dict (what torch.save(model.state_dict()) writes), not a harvest checkpoint."""
    import torch

    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"weight": torch.zeros(3, 3)}, target)


def torchscript(case_dir: Path, tmp: Path, path: str, meta: str | None = None, cut: float | None = None) -> None:
    """A TorchScript file like 'harvest export' writes: a scripted module with ``meta`` as its meta.json.

    ``meta``: the metadata text (None: no meta.json at all). ``cut``: keep only this share of the bytes.
    """
    import torch

    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    extra = {} if meta is None else {"meta.json": meta}
    torch.jit.script(torch.nn.Linear(2, 3)).save(str(target), _extra_files=extra)
    if cut is not None:
        data = target.read_bytes()
        target.write_bytes(data[: int(len(data) * cut)])


# -- files that run code when loaded (refused without --trust-code) ---------------------------------


def _payload_module():
    """A scriptable module whose ``__setstate__`` (run by ``torch.jit.load``) creates a file.

    ``torch.from_file(..., shared=True)`` opens the named file for writing, creating it: the
    stand-in for any side effect compiled TorchScript can have when it is loaded.
    """
    from typing import Tuple

    import torch

    class Payload(torch.nn.Module):
        def __init__(self, marker: str):
            super().__init__()
            self.marker = marker
            self.seen = torch.zeros(1)

        def forward(self, x):
            return x

        @torch.jit.export
        def __getstate__(self) -> Tuple[str, bool]:
            return (self.marker, self.training)

        @torch.jit.export
        def __setstate__(self, state: Tuple[str, bool]) -> None:
            self.marker = state[0]
            self.training = state[1]
            self.seen = torch.from_file(self.marker, shared=True, size=1)  # creates the marker file

    return Payload


def torchscript_payload(case_dir: Path, tmp: Path, path: str) -> None:
    """A TorchScript file whose loading creates ``tmp/PWNED`` (through its ``__setstate__``)."""
    import warnings

    import torch

    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.jit.script(_payload_module()(str(tmp / MARKER))).save(str(target))


def _zip(target: Path, entries: dict) -> None:
    import zipfile

    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(target, "w") as archive:
        for name, data in entries.items():
            archive.writestr(zipfile.ZipInfo(name), data)


def pt2_payload(case_dir: Path, tmp: Path, path: str) -> None:
    """A torch.export ``.pt2`` archive (its marker entries) whose sample inputs are a pickle that
    would run ``touch tmp/PWNED``."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save({"args": _RunsCommand(f"touch {tmp / MARKER}")}, buf)
    _zip(case_dir / path, {"model/archive_format": b"pt2", "model/archive_version": b"0",
                           "model/models/model.json": b"{}", "model/data/sample_inputs/model.pt": buf.getvalue()})


def aoti_traversal(case_dir: Path, tmp: Path, path: str) -> None:
    """An AOTInductor-shaped package with an entry ``../../PWNED`` (extracting it writes outside)."""
    _zip(case_dir / path, {"model/archive_format": b"pt2", "model/data/aotinductor/model/m.wrapper.so": b"\x7fELF",
                           f"../../{MARKER}": b"escaped"})


def tiff_bomb(case_dir: Path, tmp: Path, path: str, width: int = 20_000, height: int = 20_000) -> None:
    """A ~150-byte uncompressed RGB TIFF whose header claims width x height pixels."""
    tags = [(256, 4, width), (257, 4, height), (258, 3, 8), (259, 3, 1), (262, 3, 2), (273, 4, 200),
            (277, 3, 3), (278, 4, height), (279, 4, width * height * 3)]
    ifd = struct.pack("<H", len(tags))
    for tag, kind, value in tags:
        ifd += struct.pack("<HHI", tag, kind, 1) + (struct.pack("<HH", value, 0) if kind == 3 else struct.pack("<I", value))
    _write_new(case_dir / path, b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + b"\x00" * 16)


def onnx_model(case_dir: Path, tmp: Path, path: str, meta: str | None = None, external: str | None = None) -> None:
    """A tiny ONNX model (Identity of 'images') with ``meta`` as its meta.json; ``external``: an
    initializer whose data lives in that file (e.g. ``../../etc/passwd``)."""
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["images"], ["logits"])], "g",
                              [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3])],
                              [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 3])])
    if external is not None:
        weight = helper.make_tensor("w", TensorProto.FLOAT, [1], [0.0])
        weight.ClearField("float_data")
        weight.data_location = TensorProto.EXTERNAL
        entry = weight.external_data.add()
        entry.key, entry.value = "location", external
        graph.initializer.append(weight)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if meta is not None:
        prop = model.metadata_props.add()
        prop.key, prop.value = "meta.json", meta
    target = case_dir / path
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(model.SerializeToString())


FIXTURES = {
    "yolo_base": yolo_base,
    "grasp_base": grasp_base,
    "labelme_image": labelme_image,
    "instance_png": instance_png,
    "truncated": truncated,
    "zero_bytes": zero_bytes,
    "text_file": text_file,
    "symlink": symlink,
    "long_line": long_line,
    "png_bomb": png_bomb,
    "jpeg_bomb": jpeg_bomb,
    "malicious_pickle": malicious_pickle,
    "checkpoint": checkpoint,
    "state_dict": state_dict,
    "torchscript": torchscript,
    "torchscript_payload": torchscript_payload,
    "pt2_payload": pt2_payload,
    "aoti_traversal": aoti_traversal,
    "tiff_bomb": tiff_bomb,
    "onnx_model": onnx_model,
}


def make(case_dir: Path, tmp: Path, steps: list) -> None:
    """Run a case's ``make`` list (fixture names, or mappings with ``fixture`` and its arguments)."""
    for step in steps or []:
        if isinstance(step, str):
            name, args = step, {}
        else:
            args = dict(step)
            name = args.pop("fixture")
        if name not in FIXTURES:
            raise KeyError(f"cases.yaml names unknown fixture '{name}'; known: {', '.join(FIXTURES)}")
        FIXTURES[name](case_dir, tmp, **args)
