"""Problems found in a dataset: what ``harvest data check`` prints and training counts/skips."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Problem:
    """One problem in one file.

    Attributes:
        kind: short stable identifier, e.g. ``wrong_value_count``, ``unreadable_image``.
        path: the file concerned.
        line: 1-based line number, or None for whole-file problems.
        message: what is wrong and what to do, one line.
        skips_image: True when the image cannot be used for training (the trainer skips it).
    """

    kind: str
    path: str
    message: str
    line: int | None = None
    skips_image: bool = True

    def __str__(self) -> str:
        where = f"{self.path}:{self.line}" if self.line is not None else self.path
        return f"{where}: {self.message}"


@dataclass
class ProblemLog:
    """Problems collected over a dataset, countable by kind."""

    problems: list[Problem] = field(default_factory=list)

    def add(self, problem: Problem) -> None:
        self.problems.append(problem)

    def extend(self, problems) -> None:
        self.problems.extend(problems)

    def by_kind(self) -> Counter:
        return Counter(p.kind for p in self.problems)

    def __len__(self) -> int:
        return len(self.problems)

    def __iter__(self):
        return iter(self.problems)
