"""Scalar arithmetic for the compiled kernels that rounds exactly like numpy's array code.

The perception kernels replace numpy expressions such as ``cells * rot + shift`` and
``np.abs(dz)`` on complex arrays. numpy evaluates them with SIMD loops whose rounding
depends on the CPU: on machines with fused multiply-add (x86-64-v3, AArch64) a complex
product is ``fma(a.re, b.re, -(a.im * b.im)) + i fma(a.re, b.im, a.im * b.re)`` and a
complex magnitude ``L * sqrt(fma(S / L, S / L, 1))`` (L, S the larger and smaller of
``|re|, |im|``). A one-ulp difference can move a hit across a cell edge or flip the
Delaunay triangulation of four cocircular lattice points (and so a concave hull), so the
kernels reproduce numpy's rounding exactly. Which rounding numpy uses on this machine is
probed once at import (:data:`CMUL_FUSED`, :data:`CABS_MODE`) and passed to the kernels.

:func:`fma` is ``a * b + c`` with a single rounding: one machine instruction in compiled
code (``llvm.fma``), an exact rational computation in plain Python.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from obstaware._jit import ENABLED, njit

__all__ = ["CABS_MODE", "CMUL_FUSED", "cabs", "cmul", "fma"]


def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` rounded once (IEEE 754 fusedMultiplyAdd), for floats."""
    if math.isfinite(a) and math.isfinite(b) and math.isfinite(c):
        exact = Fraction(a) * Fraction(b) + Fraction(c)
        if exact != 0:
            return float(exact)  # correctly rounded (round half to even)
    return a * b + c  # zero results (for the sign of zero), inf and NaN: as the unfused formula


if ENABLED:
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic, overload

    @intrinsic
    def _llvm_fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            d = ir.DoubleType()
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
            return builder.call(fn, args)

        return sig, codegen

    @overload(fma)
    def _fma_impl(a, b, c):  # type: ignore[no-untyped-def]
        def impl(a, b, c):  # type: ignore[no-untyped-def]
            return _llvm_fma(float(a), float(b), float(c))

        return impl


@njit
def cmul(ar: float, ai: float, br: float, bi: float, fused: bool) -> tuple[float, float]:
    """``(ar + i ai) * (br + i bi)`` rounded as numpy's complex multiply (``fused``: with FMA)."""
    if fused:
        return fma(ar, br, -(ai * bi)), fma(ar, bi, ai * br)
    return ar * br - ai * bi, ar * bi + ai * br


@njit
def cabs(re: float, im: float, mode: int) -> float:
    """``|re + i im|`` rounded as numpy's ``np.abs`` of a complex array.

    ``mode`` (see :data:`CABS_MODE`): 0 ``hypot``; 1 ``L * sqrt((S / L)**2 + 1)``;
    2 the same with the square and the sum fused.
    """
    if mode == 0:
        return math.hypot(re, im)
    a, b = abs(re), abs(im)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    big, small = (a, b) if a >= b else (b, a)
    ratio = small / big if big != 0.0 else 0.0
    if mode == 2:
        return big * math.sqrt(fma(ratio, ratio, 1.0))
    return big * math.sqrt(ratio * ratio + 1.0)


def _probe_cmul() -> bool:
    """Whether numpy's complex multiply is fused on this machine."""
    # (1 + 2**-27)**2 - 1 * 1 is 2**-26 + 2**-54 exactly, 2**-26 after rounding the square.
    z = np.full(16, complex(1.0 + 2.0**-27, 1.0))
    return bool((z * z).real[0] != 2.0**-26)


def _probe_cabs() -> int:
    """Which :func:`cabs` mode reproduces numpy's complex magnitude on this machine."""
    k = np.arange(1, 257, dtype=np.float64)
    z = np.sin(k * 12.9898) * 43.758 + 1j * np.cos(k * 78.233) * 0.37
    z[:4] = (0.0, 3.0, 2.0j, -4.5 + 1e-9j)
    want = np.abs(z)
    for mode in (2, 1, 0):
        py_cabs = getattr(cabs, "py_func", cabs)  # the plain Python function
        got = np.array([py_cabs(v.real, v.imag, mode) for v in z.tolist()])
        if np.array_equal(got, want):
            return mode
    return 0  # none matches exactly: hypot, correct to within an ulp


#: numpy's complex multiply rounds ``a.re * b.re - a.im * b.im`` once (fused multiply-add).
CMUL_FUSED: bool = _probe_cmul()
#: The :func:`cabs` mode that matches ``np.abs`` of complex arrays here.
CABS_MODE: int = _probe_cabs()
