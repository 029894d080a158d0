"""The one way harvest parses a JSON file a user hands it (COCO annotations and results, Labelme).

``json.loads`` fails on hostile text in three ways beyond bad syntax: an integer literal of more
than ``sys.get_int_max_str_digits()`` digits (4300 by default; a plain ``ValueError``), nesting
deeper than the interpreter's recursion limit (``RecursionError``), and — without failing —
``1e400`` becomes ``inf`` and a 400-digit integer stays an int that overflows when made a float.
:func:`parse_json` turns the failures into one :class:`~harvest.errors.HarvestError` naming the file
(and line); the readers check every number they use for being finite (``inf`` and overflowing
integers are refused there, naming the entry).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from harvest.errors import HarvestError


def parse_json(text: str, path: str | Path) -> Any:
    """``json.loads(text)``; every parse failure is a HarvestError naming ``path``.

    Raises:
        HarvestError: bad syntax (with its line and column), an integer of more digits than Python
            converts, or nesting deeper than the recursion limit.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise HarvestError(f"not valid JSON ({exc.msg}, column {exc.colno}); fix the syntax or re-export the file",
                           path, exc.lineno) from None
    except ValueError as exc:  # "Exceeds the limit (4300 digits) for integer string conversion: ..."
        what = (f"an integer has more than {sys.get_int_max_str_digits()} digits" if "digits" in str(exc)
                else f"a value cannot be read ({str(exc)[:80]})")
        raise HarvestError(f"not valid JSON here: {what}; no real annotation has one — fix or re-export the file",
                           path) from None
    except RecursionError:
        raise HarvestError("JSON nested too deeply to read; no real annotation file is — fix or re-export it",
                           path) from None
