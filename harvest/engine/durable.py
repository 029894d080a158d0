"""The one durable, atomic file write of the toolkit: a crash at any moment leaves the old file or
the new one at ``path``, never a torn mix.

Every writer goes the same way:

1. write a temporary file in the *same folder* as ``path`` (``os.replace`` is atomic only within
   one filesystem), named ``.<name>.<pid>.<random>.tmp`` so that two writers never share one;
2. flush and ``fsync`` it (the data is on disk before the name points at it);
3. ``os.replace`` it over ``path`` (atomic on POSIX and Windows);
4. ``fsync`` the folder, so that the rename itself survives a power loss (skipped where the
   platform cannot open a folder, e.g. Windows).

If anything fails before the rename — an exception in the writer, a full disk, ``KeyboardInterrupt``
— the temporary file is removed and the error propagates; ``path`` is untouched. A failure the user
can fix (ENOSPC, EDQUOT, EACCES, EPERM, EROFS, EFBIG) propagates as :class:`WriteError`, a
``HarvestError`` (one ``error:`` line naming the file) that is still an ``OSError``. Only a process
killed outright (SIGKILL, power loss) can leave a temporary file behind, and then ``path`` still
holds the old complete file.

Three ways in, for three kinds of writer:

- :func:`durable_write_bytes` / :func:`durable_write_text`: the content is in memory;
- :func:`durable_file`: the writer streams to a file object (``torch.save(obj, fh)``, ``np.savez``);
- :func:`durable_path`: the writer insists on a file name (``torch.onnx.export``, ``onnx.save``,
  ``torch.jit.save``); it writes to the yielded temporary path.

A whole new folder (``data coco``/``masks``/``labelme`` writing a dataset) goes the same way with
:func:`durable_folder`: built under a temporary name beside it, renamed into place last, removed
on any failure.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
from pathlib import Path
from typing import IO, Iterator

from harvest.errors import HarvestError

__all__ = ["WriteError", "durable_file", "durable_folder", "durable_path", "durable_write_bytes",
           "durable_write_text", "write_error"]

# failures the user can fix (space, quota, permissions, a read-only mount): a HarvestError naming the file
_USER_ERRNOS = {errno.ENOSPC: "free disk space or write elsewhere", errno.EDQUOT: "free quota or write elsewhere",
                errno.EACCES: "check the folder's permissions or write elsewhere",
                errno.EPERM: "check the folder's permissions or write elsewhere",
                errno.EROFS: "the filesystem is read-only: write elsewhere",
                errno.EFBIG: "the file is too large for this filesystem: write elsewhere"}


class WriteError(HarvestError, OSError):
    """A write failed for a reason the user can fix (full disk, no permission); still an OSError."""


def write_error(exc: OSError, path: Path) -> WriteError | None:
    """``exc`` as a :class:`WriteError` naming ``path`` when the user can fix it (full disk, permissions),
    else None. A WriteError raised for a temporary file is named again for ``path``."""
    hint = _USER_ERRNOS.get(exc.errno)
    if hint is None:
        return None
    name = errno.errorcode.get(exc.errno, str(exc.errno))
    error = WriteError(f"cannot write ({exc.strerror or name}, {name}); {hint}; nothing was written", path)
    error.errno, error.strerror = exc.errno, exc.strerror
    return error


def _temp_name(path: Path, keep_suffix: bool = False) -> Path:
    # keep_suffix: readers that look at the name (torch's .pt2 loader warns otherwise) see the real suffix
    tail = path.suffix if keep_suffix else ""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{tail}")


def _remove_quietly(tmp: Path) -> None:
    try:
        tmp.unlink()
    except OSError:  # already gone, or the folder forbids it: the original error matters more
        pass


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open a folder; the rename is still atomic there
        return
    try:
        os.fsync(fd)
    except OSError:  # some filesystems refuse fsync on a folder
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def durable_path(path: str | Path, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for a writer that needs a file name; when the block
    ends without an exception, the file there is fsynced and renamed over ``path``.

    The writer must leave a file at the yielded path (it may create, truncate or rewrite it); the
    block may also read it back and check it first (``harvest export`` runs its parity check there,
    so a file that never passed it never gets the final name). Any exception (including
    ``KeyboardInterrupt``) removes the temporary file and propagates. ``keep_suffix``: the temporary
    name ends with ``path``'s suffix too (``.x.pt2.<pid>.<random>.tmp.pt2``), for readers that look at it.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise (write_error(exc, path.parent) or exc) from None
    tmp = _temp_name(path, keep_suffix)
    try:
        yield tmp
        with open(tmp, "r+b") as fh:  # writable handle: Windows refuses fsync on a read-only one
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _remove_quietly(tmp)
        error = write_error(exc, path)
        if error is None:
            raise
        raise error from None
    except BaseException:
        _remove_quietly(tmp)
        raise
    _fsync_folder(path.parent)


@contextlib.contextmanager
def durable_file(path: str | Path, mode: str = "wb", encoding: str | None = None,
                 newline: str | None = None) -> Iterator[IO]:
    """Yield an open temporary file beside ``path`` (``mode`` "wb" or "w"); when the block ends
    without an exception it is flushed, fsynced, closed and renamed over ``path``.

    Text mode defaults to UTF-8 and ``newline=""`` (no newline translation: the bytes written
    are the same on every platform). Any exception removes the temporary file and propagates.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"durable_file writes whole files: mode 'wb' or 'w', got {mode!r}")
    if mode == "w":
        encoding = encoding or "utf-8"
        newline = "" if newline is None else newline
    with durable_path(path) as tmp:
        with open(tmp, mode, encoding=encoding, newline=newline) as fh:
            yield fh
            fh.flush()


def durable_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` durably and atomically (see the module docstring); returns ``path``."""
    with durable_file(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def durable_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` durably and atomically, without newline translation; returns ``path``."""
    with durable_file(path, "w", encoding=encoding) as fh:
        fh.write(text)
    return Path(path)


@contextlib.contextmanager
def durable_folder(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` to build a new folder in; when the block ends
    without an exception, every file in it is fsynced and the folder is renamed to ``path``.

    ``path`` must not exist or be an empty folder (it is replaced). Any exception removes the
    temporary folder and propagates, a user-fixable write failure as :class:`WriteError` naming
    ``path``: a full disk leaves no half-written dataset behind.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = _temp_name(path)
        tmp.mkdir()
    except OSError as exc:
        raise (write_error(exc, path) or exc) from None
    try:
        yield tmp
        for file in sorted(p for p in tmp.rglob("*") if p.is_file()):
            with open(file, "r+b") as fh:
                os.fsync(fh.fileno())
        if path.is_dir():
            path.rmdir()  # empty (the caller checked): os.replace wants no folder in the way on every platform
        os.replace(tmp, path)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        error = write_error(exc, path)
        if error is None:
            raise
        raise error from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_folder(path.parent)
