r"""The adaptive index alpha and the blended desired velocity (paper Eq. 3).

.. math::

    \alpha(t_c) = 1 - \frac{\left\|\int_{t_c - W_l}^{t_c} v_{adm}\,dt\right\|}
                           {\left\|\int_{t_c - W_l}^{t_c} v_h\,dt\right\| + \epsilon},
    \qquad v_d = v_{adm} + \alpha\, v_h

with :math:`\alpha` clipped to [0, 1]. Both integrals are displacements over the
window, so :math:`\epsilon` is in metres. A rigid object moves the hand with the
robot, the admittance alone explains the motion and :math:`\alpha \to 0`; a highly
deformable one transmits little force while the hand moves, so :math:`\alpha \to 1`
and the robot follows the hand velocity.

The window is defined by the samples' time stamps, so irregular steps are fine. The
integrals take the velocity as linear between samples (the trapezoid rule), also for the
part of an interval cut by the window's left edge, so they are exact for piecewise-linear
velocities. Until :math:`W_l` of history exists,
the window is whatever history there is (a partial window); on the first sample both
integrals are zero and :math:`\alpha = 1`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from obstaware.control import kernels as _k
from obstaware.control.admittance import _vec3
from obstaware.control.config import BlenderConfig
from obstaware.errors import DataError

__all__ = ["AdaptiveBlender"]


class AdaptiveBlender:
    """Sliding-window adaptive index alpha(t) and v_d = v_adm + alpha v_h.

    Args:
        window: W_l [s]; default 0.5 (paper).
        eps: epsilon of Eq. 3 [m]; default 1e-3.
        config: A full :class:`~obstaware.control.config.BlenderConfig`; ``window`` and
            ``eps`` override its fields.
    """

    def __init__(
        self,
        window: float | None = None,
        eps: float | None = None,
        *,
        config: BlenderConfig | None = None,
    ) -> None:
        overrides: dict[str, Any] = {}
        if window is not None:
            overrides["window"] = window
        if eps is not None:
            overrides["eps"] = eps
        if overrides:
            base = config.model_dump() if config is not None else {}
            config = BlenderConfig(**{**base, **overrides})
        self.config = config if config is not None else BlenderConfig()
        # the state and a ring of samples (stamp, running integrals of v_adm and v_h since
        # reset (6), v_adm and v_h (6)) for the compiled update (obstaware.control.kernels);
        # the ring starts with room for 2 windows at 500 Hz and doubles when it must
        self._s = np.zeros(_k.B_SIZE)
        self._s[_k.B_WINDOW] = self.config.window
        self._s[_k.B_EPS] = self.config.eps
        self._ring = np.zeros((max(64, int(1000 * self.config.window) + 8), 13))
        self._update = _k.blender_step
        self.reset()

    @property
    def alpha(self) -> float:
        """The last alpha (1.0 before the first update)."""
        return float(self._s[_k.B_ALPHA])

    def displacements(self) -> tuple[np.ndarray, np.ndarray]:
        """The last window's integrals (int v_adm dt, int v_h dt) [m], each shape (3,)."""
        d = self._s[_k.B_DISP : _k.B_DISP + 6]
        return d[:3].copy(), d[3:].copy()

    def reset(self) -> None:
        """Forget the history; the next sample starts a new (partial) window."""
        s = self._s
        s[_k.B_HEAD] = s[_k.B_COUNT] = 0.0
        s[_k.B_ALPHA] = 1.0
        s[_k.B_DISP : _k.B_DISP + 6] = 0.0

    def update(
        self, v_adm: npt.ArrayLike, v_h: npt.ArrayLike, stamp: float
    ) -> tuple[np.ndarray, float]:
        """Add one sample and return the blended velocity.

        Args:
            v_adm: Admittance velocity [m/s], shape (3,).
            v_h: Operator hand velocity [m/s], shape (3,), same frame as ``v_adm``.
            stamp: Sample time [s]; must not decrease.

        Returns:
            ``(v_d, alpha)``: v_d [m/s] shape (3,), alpha in [0, 1].

        Raises:
            DataError: non-finite or malformed input, or a stamp earlier than the last.
        """
        ax, ay, az = _vec3(v_adm, "v_adm")
        hx, hy, hz = _vec3(v_h, "v_h")
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise DataError(f"stamp must be finite [s], got {stamp!r}")
        alpha = self._update(self._s, self._ring, ax, ay, az, hx, hy, hz, stamp)
        if alpha == _k.BLENDER_FULL:
            self._grow()
            alpha = self._update(self._s, self._ring, ax, ay, az, hx, hy, hz, stamp)
        if alpha == _k.BLENDER_BACKWARDS:
            raise DataError(f"stamp went backwards: {stamp!r} s after {self._last_stamp()!r} s")
        return np.array([ax + alpha * hx, ay + alpha * hy, az + alpha * hz]), alpha

    # ------------------------------------------------------------------ internals
    def _last_stamp(self) -> float | None:
        count = int(self._s[_k.B_COUNT])
        if count == 0:
            return None
        cap = self._ring.shape[0]
        return float(self._ring[(int(self._s[_k.B_HEAD]) + count - 1) % cap, 0])

    def _grow(self) -> None:
        """Double the ring, oldest sample first (samples come faster than it was made for)."""
        cap = self._ring.shape[0]
        count = int(self._s[_k.B_COUNT])
        order = (int(self._s[_k.B_HEAD]) + np.arange(count)) % cap
        ring = np.zeros((2 * cap, 13))
        ring[:count] = self._ring[order]
        self._ring = ring
        self._s[_k.B_HEAD] = 0.0
