"""The toolkit's one error type.

Anything the user can fix (a missing file, a malformed label, an impossible option) raises
``HarvestError``. The CLI turns it into one ``error: ...`` line and exit status 2; every other
exception is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class HarvestError(Exception):
    """A problem with the user's input, stated as one line: what, where, and what to do.

    Args:
        message: what is wrong and how to fix it.
        path: the file concerned, if any (prefixed to the message).
        line: 1-based line number in ``path``, if any.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        self.message = message
        self.path = str(path) if path is not None else None
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = f"{self.path}:{self.line}: " if self.line is not None else f"{self.path}: "
        return f"{where}{self.message}"
