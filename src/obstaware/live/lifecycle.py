"""The life cycle the live loops share: compile, open the devices, run, stop, close.

A loop owns its devices in an :class:`contextlib.ExitStack` (closed in reverse order of
opening, so the devices that must stop first are opened last) and a
:class:`~obstaware.live.runner.LiveRunner`. Subclasses say what to compile and what to
open; everything else (idempotent ``open``, ``close`` that stops the tasks before the
devices, ``with``) is here once.
"""

from __future__ import annotations

import contextlib
from typing import Any, Self

__all__ = ["LoopLifecycle"]


class LoopLifecycle:
    """Base class of :class:`~obstaware.live.warning_loop.WarningLoop` and
    :class:`~obstaware.live.carrying_loop.CarryingLoop`.

    Subclasses call ``super().__init__()`` and implement :meth:`_warm_up` and
    :meth:`_open_devices`; they have a ``runner``.
    """

    runner: Any

    def __init__(self) -> None:
        self._stack = contextlib.ExitStack()
        self._opened = False

    def open(self) -> Self:
        """Compile the kernels the loop runs (see :func:`obstaware.warmup.warm_up`), then open
        the devices; a device that fails to open closes the ones opened before it."""
        if self._opened:
            return self
        self._warm_up()  # before any sensor streams: the first cycle must not compile
        try:
            self._open_devices()
        except BaseException:
            self._stack.close()
            raise
        self._opened = True
        return self

    def close(self) -> None:
        """Stop the tasks, then close every device (and the recording)."""
        self.runner.stop()
        try:
            if self.runner.running:
                self.runner.join()
        finally:
            self._close_devices()

    def stop(self) -> None:
        """Ask the tasks to stop (returns at once)."""
        self.runner.stop()

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- hooks
    def _warm_up(self) -> None:
        """Compile the kernels this loop calls."""
        raise NotImplementedError

    def _open_devices(self) -> None:
        """Open the devices into ``self._stack``."""
        raise NotImplementedError

    def _close_devices(self) -> None:
        self._stack.close()
