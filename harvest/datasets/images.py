"""Safe image reading: size from the header before decoding, truncation checks, RGB out.

Images are read as bytes and decoded with ``cv2.imdecode`` (no path-encoding surprises, one
read per file). Before decoding, the pixel count is read from the file header (JPEG, PNG, BMP,
WebP, GIF, TIFF; other formats through Pillow's lazy ``Image.open``, which reads the header only)
and compared with the pixel limit, so a decompression bomb (a tiny file that claims a huge image)
is refused without allocating it. The limit is ``MAX_PIXELS`` (~179 megapixels, 13k x 13k) unless
the environment variable ``HARVEST_MAX_PIXELS`` sets another (:func:`pixel_limit`); every reader of
images (import, check, train, eval, predict) goes through this module. JPEG and PNG files are also checked for their end
marker: OpenCV decodes a truncated JPEG with a grey bottom and only a warning, which would
silently train on half an image.
"""

from __future__ import annotations

import io
import os
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from harvest.datasets.problems import Problem
from harvest.errors import HarvestError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff", ".gif")
MAX_PIXELS = 178_956_970  # ~ 13k x 13k; far above any camera frame, far below a bomb's claim
MAX_FILE_BYTES = 512 * 2**20  # an image (or label) file larger than this is refused before it is read
PIXELS_ENV = "HARVEST_MAX_PIXELS"


def pixel_limit(max_pixels: int | None = None) -> int:
    """The pixel limit in force: ``max_pixels`` if given, else ``$HARVEST_MAX_PIXELS``, else ``MAX_PIXELS``.

    Raises:
        HarvestError: ``HARVEST_MAX_PIXELS`` is not a positive integer.
    """
    if max_pixels is not None:
        return int(max_pixels)
    text = os.environ.get(PIXELS_ENV, "").strip()
    if not text:
        return MAX_PIXELS
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise HarvestError(f"{PIXELS_ENV}={text!r} must be a positive integer (pixels per image, e.g. {MAX_PIXELS})")
    return value


def not_a_regular_file(path: Path, max_bytes: int = MAX_FILE_BYTES) -> str | None:
    """Why ``path`` must not be read whole, or None: a device/FIFO (a link to /dev/zero would be read
    forever) or a file over ``max_bytes``. Missing files are left to the caller's own message."""
    try:
        info = path.stat()
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode):
        return "not a regular file (a device, FIFO or folder, e.g. a link to /dev/zero); replace it with the file"
    if info.st_size > max_bytes:
        return f"file is {info.st_size / 2**20:.0f} MB (> {max_bytes // 2**20} MB); this is not a camera frame or label"
    return None


def outside_folder(root: Path, path: Path, name: str | None = None) -> str | None:
    """Why ``path`` must not be read as part of the input folder ``root``, or None.

    ``name`` is the path as the label file wrote it (checked for being absolute or climbing out
    with ``..``); ``path`` itself is then resolved, so a symbolic link leading out of ``root`` is
    refused as such.
    """
    if name is not None:
        posix = name.replace("\\", "/")
        if posix.startswith("/") or (len(posix) > 1 and posix[1] == ":"):
            return f"'{name[:80]}' is an absolute path; image paths must be relative to the label file's folder"
    base = Path(os.path.normpath(root.absolute()))
    written = Path(os.path.normpath(path.absolute()))
    if written != base and base not in written.parents:
        return f"'{(name or str(path))[:80]}' points outside {root}; image paths must stay inside the input folder"
    real_root, real = root.resolve(), path.resolve()
    if real != real_root and real_root not in real.parents:
        return (f"'{(name or str(path))[:80]}' is a symbolic link (or lies under one) pointing outside {root}, to "
                f"{str(real)[:80]}; copy the file into the folder instead")
    return None


@dataclass(frozen=True)
class ImageInfo:
    """What the header says about an image file.

    Attributes:
        width, height: pixels (0 when the header could not be read).
        format: 'jpeg', 'png', 'bmp', 'webp', 'gif', 'tiff' or 'other'.
    """

    width: int
    height: int
    format: str


def is_image_file(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """Walk the JPEG markers up to the first SOFn frame header; returns (w, h)."""
    i = 2
    n = len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2:i + 4])
        if length < 2:
            return None
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            if i + 9 > n:
                return None
            height, width = struct.unpack(">HH", data[i + 5:i + 9])
            return width, height
        i += 2 + length
    return None


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    """ImageWidth (tag 256) and ImageLength (257) of a classic TIFF's first IFD; (w, h) or None."""
    order = "<" if data[:2] == b"II" else ">"
    if len(data) < 8:
        return None
    (offset,) = struct.unpack(order + "I", data[4:8])
    if offset + 2 > len(data):
        return None
    (count,) = struct.unpack(order + "H", data[offset:offset + 2])
    size = {}
    for k in range(count):
        entry = data[offset + 2 + 12 * k: offset + 14 + 12 * k]
        if len(entry) < 12:
            return None
        tag, kind = struct.unpack(order + "HH", entry[:4])
        if tag in (256, 257):
            if kind == 3:  # SHORT
                (size[tag],) = struct.unpack(order + "H", entry[8:10])
            elif kind == 4:  # LONG
                (size[tag],) = struct.unpack(order + "I", entry[8:12])
            else:
                return None
    return (size[256], size[257]) if 256 in size and 257 in size else None


def _pillow_size(data: bytes) -> tuple[int, int] | None:
    """(w, h) from Pillow's lazy open (the header only, nothing decoded); None if Pillow cannot tell."""
    try:
        from PIL import Image
    except ImportError:
        return None
    try:
        with Image.open(io.BytesIO(data)) as image:  # lazy: reads the header, decodes nothing
            return image.size
    except Exception:  # noqa: BLE001 - any Pillow failure means "size unknown", decided by OpenCV below
        return None


def probe_bytes(data: bytes) -> ImageInfo:
    """Read format and size from the first bytes of an image file (no decoding).

    Returns width = height = 0 when the format is recognised but its header is broken, and
    format 'other' for other formats: their size from Pillow's header reader where it knows the
    format, else 0.
    """
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        size = _tiff_size(data)
        return ImageInfo(*(size or (0, 0)), "tiff")
    if data[:3] == b"\xff\xd8\xff":
        size = _jpeg_size(data)
        return ImageInfo(*(size or (0, 0)), "jpeg")
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if len(data) >= 24 and data[12:16] == b"IHDR":
            width, height = struct.unpack(">II", data[16:24])
            return ImageInfo(width, height, "png")
        return ImageInfo(0, 0, "png")
    if data[:2] == b"BM":
        if len(data) >= 26:
            width, height = struct.unpack("<ii", data[18:26])
            return ImageInfo(abs(width), abs(height), "bmp")
        return ImageInfo(0, 0, "bmp")
    if data[:6] in (b"GIF87a", b"GIF89a"):
        if len(data) >= 10:
            width, height = struct.unpack("<HH", data[6:10])
            return ImageInfo(width, height, "gif")
        return ImageInfo(0, 0, "gif")
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP" and len(data) >= 30:
        chunk = data[12:16]
        if chunk == b"VP8 ":
            width, height = struct.unpack("<HH", data[26:30])
            return ImageInfo(width & 0x3FFF, height & 0x3FFF, "webp")
        if chunk == b"VP8L":
            bits = int.from_bytes(data[21:25], "little")
            return ImageInfo((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1, "webp")
        if chunk == b"VP8X":
            return ImageInfo(int.from_bytes(data[24:27], "little") + 1,
                             int.from_bytes(data[27:30], "little") + 1, "webp")
    return ImageInfo(*(_pillow_size(data) or (0, 0)), "other")


def _truncated(data: bytes, fmt: str) -> bool:
    if fmt == "jpeg":
        # trailing zero padding after EOI is common (some cameras); the EOI marker must be there
        return not data.rstrip(b"\x00").endswith(b"\xff\xd9")
    if fmt == "png":
        return b"IEND" not in data[-32:]
    return False


def inspect_image(path: str | Path, max_pixels: int | None = None,
                  decode: bool = False) -> tuple[ImageInfo | None, list[Problem]]:
    """Check one image file without trusting it.

    Reads the header and the end of the file; with ``decode=True`` also decodes it (slow,
    catches corrupt image data that a valid header and end marker hide). ``max_pixels``: the
    limit (None: :func:`pixel_limit`).

    Returns:
        (info, problems): ``info`` is None when the file cannot be used; every problem skips the image.
    """
    path = Path(path)
    refused = not_a_regular_file(path)
    if refused:
        return None, [Problem("unreadable_image", str(path), refused)]
    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, [Problem("unreadable_image", str(path),
                              f"cannot read image ({exc.strerror or exc}); check the file's permissions")]
    return inspect_bytes(data, str(path), max_pixels, decode)


def inspect_bytes(data: bytes, where: str, max_pixels: int | None = None,
                  decode: bool = False) -> tuple[ImageInfo | None, list[Problem]]:
    """Like :func:`inspect_image` on bytes already read; ``where`` names the file in messages."""
    if len(data) == 0:
        return None, [Problem("zero_size_image", where, "image file is empty (0 bytes); re-export or remove it")]
    max_pixels = pixel_limit(max_pixels)
    info = probe_bytes(data)
    if info.format != "other" and (info.width == 0 or info.height == 0):
        return None, [Problem("unreadable_image", where,
                              f"{info.format} header is broken or reports a zero size; re-export the image")]
    if info.width * info.height > max_pixels:
        return None, [Problem("image_too_large", where,
                              f"header claims {info.width}x{info.height} pixels (> {max_pixels}); "
                              f"refusing to decode a possible decompression bomb; resize the image (or raise {PIXELS_ENV})")]
    if _truncated(data, info.format):
        return None, [Problem("truncated_image", where,
                              f"{info.format} file is truncated (no end marker); re-copy or re-export it")]
    if decode or info.format == "other":
        image = _decode(data)
        if image is None:
            return None, [Problem("unreadable_image", where,
                                  "OpenCV cannot decode this file; convert it to JPEG or PNG")]
        if info.format == "other":
            info = ImageInfo(image.shape[1], image.shape[0], "other")
    return info, []


def _decode(data: bytes) -> np.ndarray | None:
    buf = np.frombuffer(data, dtype=np.uint8)
    image = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if image is None or image.ndim != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        return None
    return image


def read_image(path: str | Path, max_pixels: int | None = None) -> np.ndarray:
    """Read an image file as RGB.

    Returns:
        (H, W, 3) uint8, RGB.

    Raises:
        HarvestError: empty, truncated, too large (by its header) or undecodable file.
    """
    path = Path(path)
    refused = not_a_regular_file(path)
    if refused:
        raise HarvestError(refused, path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise HarvestError(f"cannot read image ({exc.strerror or exc}); check the path", path) from None
    return decode_image_bytes(data, str(path), max_pixels)


def decode_image_bytes(data: bytes, where: str, max_pixels: int | None = None) -> np.ndarray:
    """Decode image bytes to (H, W, 3) uint8 RGB after the header checks; HarvestError naming ``where``."""
    info, problems = inspect_bytes(data, where, max_pixels, decode=False)
    if problems:
        raise HarvestError(problems[0].message, where)
    image = _decode(data)
    if image is None:
        raise HarvestError("OpenCV cannot decode this file; convert it to JPEG or PNG", where)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
