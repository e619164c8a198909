"""Compiled kernels: numba's ``njit`` with obstaware's settings, or plain Python.

The hot loops (the control step, the grid's ray tracing, the clustering, the simulated
lasers) are written as plain Python functions over numpy arrays and floats, and compiled
by `numba <https://numba.pydata.org>`_ on first use. numba is a core dependency: it
turns these loops into machine code without a C extension of our own to build and ship,
and the source stays readable Python that the tests can also run uncompiled.

* ``cache=True``: the machine code is kept on disk (``__pycache__`` beside the source, or
  numba's user-wide cache when that is not writable), so only the first process on a
  machine pays the compilation (about a second per kernel);
* ``nogil=True``: a kernel releases the GIL, so a live loop's other threads (belt,
  sensors) keep running while it computes;
* ``OBSTAWARE_JIT=0`` in the environment runs every kernel as plain Python (slow, for
  debugging and for platforms without numba); so does a missing numba.

Every kernel keeps its uncompiled function as ``kernel.py_func``, which tests use to check
the compiled code against the Python semantics.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

__all__ = ["ENABLED", "njit"]

F = TypeVar("F", bound=Callable[..., Any])

_disabled = os.environ.get("OBSTAWARE_JIT", "1").strip().lower() in ("0", "false", "no", "off")

_numba: Any
try:
    if _disabled:
        raise ImportError("disabled by OBSTAWARE_JIT")
    import numba as _numba
except ImportError:
    _numba = None

ENABLED: bool = _numba is not None
"""Whether kernels are compiled (numba importable and not disabled by ``OBSTAWARE_JIT``)."""


def njit(fn: F) -> F:
    """Compile ``fn`` with numba (cached, GIL released), or return it as it is.

    Either way the result has ``py_func``, the plain Python function.
    """
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return cast(F, _numba.njit(cache=True, nogil=True)(fn))
