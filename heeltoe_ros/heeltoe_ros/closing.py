"""``ClosedOnExit``: the one context-manager protocol of the suite's objects that hold a resource.

Pure Python, no ROS: the numerical packages use it (the optimiser's evaluators and worker
pool, the pattern store, the bag recorder).
"""

from __future__ import annotations

from types import TracebackType
from typing import Self


class ClosedOnExit:
    """A context manager of itself: leaving the ``with`` block calls ``close()``, or
    ``terminate()`` (by default ``close()`` too) when an exception leaves it."""

    def close(self) -> None:
        """Release what this object holds (nothing by default)."""

    def terminate(self) -> None:
        """Release it at once, after an exception (by default as ``close()``)."""
        self.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.terminate()
