"""One progress display for every long command: a tqdm bar on a terminal, plain lines (one per
tenth of the work) when standard error is a file or a pipe, so a log holds readable lines
instead of one long line of carriage returns."""

from __future__ import annotations

import sys
from typing import Any, Self

__all__ = ["progress_bar"]


class _Lines:
    """The subset of tqdm the commands use, writing ``desc: k/N unit`` at each tenth."""

    def __init__(self, total: int, desc: str, unit: str, enabled: bool) -> None:
        self.total, self.desc, self.unit, self.enabled = max(1, total), desc, unit, enabled
        self.n = 0
        self._told = -1
        self._postfix = ""

    def update(self, k: int = 1) -> None:
        self.n += k
        self.refresh()

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self._postfix = text

    def set_description_str(self, text: str, refresh: bool = True) -> None:
        self._postfix = text
        if refresh:
            self.refresh()

    def refresh(self) -> None:
        tenth = min(10, 10 * self.n // self.total)
        if self.enabled and tenth > self._told:
            self._told = tenth
            extra = f" ({self._postfix})" if self._postfix else ""
            print(f"{self.desc}: {self.n}/{self.total} {self.unit}{extra}", file=sys.stderr,
                  flush=True)

    def write(self, text: str, file: Any = None) -> None:
        if self.enabled:
            print(text, file=file or sys.stderr, flush=True)

    def close(self) -> None:
        pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_bar(total: int, desc: str, unit: str, enabled: bool = True) -> Any:
    """A progress display over ``total`` units named ``unit`` (singular, e.g. ``"subject"``)."""
    if enabled and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit if unit == "%" else f" {unit}")
    return _Lines(total, desc, unit if unit == "%" else f"{unit}s", enabled)
