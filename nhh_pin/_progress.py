"""Progress bars for long runs: tqdm when it is installed (the ``analysis`` extra), silent otherwise."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["progress", "progress_bar"]


def progress(items: Iterable[T], enabled: bool, description: str, total: int | None = None) -> Iterator[T]:
    """Iterate over ``items``, with a tqdm bar on stderr when ``enabled`` and tqdm is available."""
    if enabled:
        try:
            from tqdm import tqdm  # noqa: PLC0415 - optional dependency
        except ImportError:
            pass
        else:
            yield from tqdm(items, desc=description, total=total, leave=False)
            return
    yield from items


class _NoBar:
    def update(self, n: int = 1) -> None:
        """Do nothing."""

    def close(self) -> None:
        """Do nothing."""


def progress_bar(total: int, enabled: bool, description: str) -> Any:
    """A bar advanced by hand (``update()``, ``close()``): tqdm when enabled and installed, else a no-op."""
    if enabled:
        try:
            from tqdm import tqdm  # noqa: PLC0415 - optional dependency
        except ImportError:
            pass
        else:
            return tqdm(total=total, desc=description, leave=False)
    return _NoBar()
