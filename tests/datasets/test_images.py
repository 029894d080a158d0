"""Safe image reading: header size before decoding, truncation, empty and garbage files."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from harvest.datasets.images import inspect_image, probe_bytes, read_image
from harvest.errors import HarvestError


def _encoded(ext: str, h=32, w=48) -> bytes:
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 2] = 200  # red in BGR
    ok, buf = cv2.imencode(ext, img)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("ext,fmt", [(".jpg", "jpeg"), (".png", "png"), (".bmp", "bmp")])
def test_header_size_matches_decoded(ext, fmt):
    info = probe_bytes(_encoded(ext))
    assert (info.width, info.height, info.format) == (48, 32, fmt)


def test_read_image_is_rgb(tmp_path):
    p = tmp_path / "x.png"
    p.write_bytes(_encoded(".png"))
    img = read_image(p)
    assert img.shape == (32, 48, 3) and img.dtype == np.uint8
    assert img[0, 0].tolist() == [200, 0, 0]


def test_zero_size(tmp_path):
    p = tmp_path / "empty.jpg"
    p.write_bytes(b"")
    info, problems = inspect_image(p)
    assert info is None and [q.kind for q in problems] == ["zero_size_image"]
    assert problems[0].message == "image file is empty (0 bytes); re-export or remove it"
    with pytest.raises(HarvestError, match="empty"):
        read_image(p)


@pytest.mark.parametrize("ext", [".jpg", ".png"])
def test_truncated(tmp_path, ext):
    data = _encoded(ext, 64, 64)
    p = tmp_path / f"cut{ext}"
    p.write_bytes(data[: len(data) * 2 // 3])
    _, problems = inspect_image(p)
    assert [q.kind for q in problems] == ["truncated_image"]


def test_garbage_is_unreadable(tmp_path):
    p = tmp_path / "noise.jpg"
    p.write_bytes(b"this is not an image at all")
    info, problems = inspect_image(p, decode=True)
    assert info is None and problems[0].kind == "unreadable_image"


def test_decompression_bomb_refused_before_decoding(tmp_path):
    # a valid PNG signature + IHDR claiming 100000 x 100000 pixels, with a tiny body
    ihdr = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 2, 0, 0, 0)
    chunk = lambda kind, body: struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 10)) + chunk(b"IEND", b"")
    p = tmp_path / "bomb.png"
    p.write_bytes(data)
    _, problems = inspect_image(p)
    assert problems[0].kind == "image_too_large"
    with pytest.raises(HarvestError, match="decompression bomb"):
        read_image(p)
