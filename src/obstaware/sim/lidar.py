"""Simulated 2D safety laser scanners (microScan3-like), ray-cast against the world.

Each scanner casts its beams in its scan plane (0.3 m above the floor on the Kairos)
against line segments (walls, box sides) and circles (the operator's legs): one
compiled kernel (:func:`cast_beams`) per scan takes every beam against every object,
culls the box sides that face away, adds the noise and applies the dropouts and the
range limits. A beam returns the nearest hit; beyond ``range_max`` (or no hit) it reads
``+inf`` ("no return", like the ROS driver); a dropout reads NaN (invalid). Gaussian
range noise and dropouts come from a seeded generator, so a run is repeatable.

The output is a :class:`~obstaware.Scan` in the laser frame, exactly what the real
scanner adapter produces, so the perception code cannot tell the difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from obstaware._jit import njit
from obstaware.errors import ConfigurationError
from obstaware.perception.scan import LaserMount, Scan

__all__ = ["RayScene", "SimulatedLidar", "cast_beams", "raycast", "segment_columns"]

_NO_CIRCLES = np.empty((0, 3))
_NO_DRAWS = np.empty(0)
_EMPTY_PARAMS = np.array([-math.inf, math.inf, 0.0, 0.0])


@njit
def cast_beams(ox: float, oy: float, c: float, s: float, rotate: bool, trig: np.ndarray,
               cols: np.ndarray, one_sided: np.ndarray, m: int, circles: np.ndarray, k: int,
               params: np.ndarray, noise: np.ndarray, drop_u: np.ndarray, out: np.ndarray) -> None:
    """Range of every beam of one scan into ``out`` (the kernel behind :func:`raycast`).

    Ray ``o + t d`` (``d`` unit) against segment ``a + u e`` (``e = b - a``, ``u`` in
    [0, 1]): with ``w = a - o`` and ``x`` the 2D cross product, ``t = (w x e) / (d x e)``
    and ``u = (w x d) / (d x e)``; a hit needs ``t > 0`` and ``0 <= u <= 1``. Against a
    circle of centre ``c`` and radius ``r``: ``t = d.w - sqrt((d.w)^2 - |w|^2 + r^2)``
    with ``w = c - o``. Each beam keeps its smallest ``t`` (``+inf``: no hit). Then, per
    beam, ``r = t + noise_std * noise``, ``r > range_max`` reads ``+inf``, ``r < range_min``
    NaN, and ``drop_u < dropout_prob`` NaN.

    Args:
        ox, oy: ray origin in the world frame [m].
        c, s: cosine and sine of the laser's yaw in the world frame.
        rotate: True: the directions are ``trig[0:2]`` (cos, sin of the bearings in the
            laser frame) rotated by the yaw, written into ``trig[2:4]``; False: they are
            already in ``trig[2:4]`` (unit vectors in the world frame).
        trig: shape (4, N), see ``rotate``.
        cols: shape (M', 4), rows ``[ax, ay, ex, ey]`` [m] (see :func:`segment_columns`);
            only the first ``m`` rows are used.
        one_sided: shape (M',), True for the sides of closed counter-clockwise outlines:
            skipped when the origin is not on their outer side (back-face culling).
        m: number of segments used.
        circles: shape (K', 3), rows ``[cx, cy, r]`` [m]; the first ``k`` are used.
        k: number of circles used.
        params: ``[range_min, range_max, noise_std, dropout_prob]`` [m, m, m, -].
        noise: standard normal draws, shape (N,) (read only when noise_std > 0).
        drop_u: uniform draws in [0, 1), shape (N,) (read only when dropout_prob > 0).
        out: shape (N,), receives the ranges [m].
    """
    n = out.shape[0]
    if rotate:
        for i in range(n):
            ca = trig[0, i]
            sa = trig[1, i]
            trig[2, i] = ca * c - sa * s
            trig[3, i] = ca * s + sa * c
    for i in range(n):
        out[i] = math.inf
    for j in range(m):
        ax = cols[j, 0]
        ay = cols[j, 1]
        ex = cols[j, 2]
        ey = cols[j, 3]
        # the outward normal of a CCW side a -> b is (ey, -ex): keep it if o is outside
        if one_sided[j] and not (ox - ax) * ey - (oy - ay) * ex > 0.0:
            continue
        wx = ax - ox
        wy = ay - oy
        num = wx * ey - wy * ex                          # w x e
        for i in range(n):
            dx = trig[2, i]
            dy = trig[3, i]
            den = ey * dx - ex * dy                      # d x e
            if den == 0.0:
                continue                                 # parallel: no hit (t = +-inf)
            inv = 1.0 / den
            t = num * inv
            u = (wx * dy - wy * dx) * inv                # (w x d) / (d x e)
            if t > 0.0 and u >= u * u and t < out[i]:    # u * u <= u: 0 <= u <= 1
                out[i] = t
    for j in range(k):
        wx = circles[j, 0] - ox
        wy = circles[j, 1] - oy
        r = circles[j, 2]
        q = (wx * wx + wy * wy) - r * r
        for i in range(n):
            b = wx * trig[2, i] + wy * trig[3, i]        # d . w
            disc = b * b - q
            if disc >= 0.0:
                t = b - math.sqrt(disc)
                if t > 0.0 and t < out[i]:
                    out[i] = t
    range_min = params[0]
    range_max = params[1]
    noise_std = params[2]
    dropout = params[3]
    for i in range(n):
        r = out[i]
        if noise_std > 0.0:
            r = r + noise_std * noise[i]
        if r > range_max:
            r = math.inf
        if r < range_min:
            r = math.nan
        if dropout > 0.0 and drop_u[i] < dropout:
            r = math.nan
        out[i] = r


def segment_columns(segments: npt.ArrayLike) -> np.ndarray:
    """Segments ``[ax, ay, bx, by]`` (M, 4) as the rows ``[ax, ay, ex, ey]`` (``e = b - a``)
    that :func:`cast_beams` reads, shape (M, 4), C-contiguous float64 [m]."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    cols = np.empty((seg.shape[0], 4))
    cols[:, :2] = seg[:, :2]
    cols[:, 2:] = seg[:, 2:] - seg[:, :2]
    return cols


def _circles(circles: np.ndarray | None) -> np.ndarray:
    if circles is None:
        return _NO_CIRCLES
    return np.ascontiguousarray(np.asarray(circles, dtype=np.float64).reshape(-1, 3))


@dataclass
class RayScene:
    """What the lasers can hit, in the world (odom) frame, at one instant.

    Attributes:
        segments: shape (M, 4), rows ``[ax, ay, bx, by]`` [m]: walls and box sides.
        circles: shape (K, 3), rows ``[cx, cy, r]`` [m]: the operator's legs.
        one_sided: optional bool (M,): True for the sides of closed counter-clockwise
            outlines (see :meth:`facing`); walls are two-sided.
    """

    segments: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    circles: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    one_sided: np.ndarray | None = None
    # (cols, one_sided, circles) as cast_beams reads them, computed once (see columns)
    _prepared: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False, compare=False)

    def columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The scene as :func:`cast_beams` reads it: segment columns (M, 4), the
        one-sided mask (M,) and the circles (K, 3), computed on first use."""
        if self._prepared is None:
            cols = segment_columns(self.segments)
            m = cols.shape[0]
            one = (np.zeros(m, dtype=np.bool_) if self.one_sided is None
                   else np.ascontiguousarray(np.asarray(self.one_sided, dtype=np.bool_).reshape(m)))
            self._prepared = (cols, one, _circles(self.circles))
        return self._prepared

    def facing(self, origin: tuple[float, float]) -> np.ndarray:
        """The segments a laser at ``origin`` can hit first.

        ``one_sided`` marks sides of closed counter-clockwise outlines (boxes): a ray
        from outside always meets such a box on a side that faces it, so the sides
        facing away are dropped (back-face culling; about half the box sides).
        :func:`cast_beams` does the same test per side.
        """
        if self.one_sided is None:
            return self.segments
        seg = self.segments
        # outward normal of a CCW side a->b is (ey, -ex); keep it if the origin is outside
        side = (origin[0] - seg[:, 0]) * (seg[:, 3] - seg[:, 1]) - (origin[1] - seg[:, 1]) * (seg[:, 2] - seg[:, 0])
        return seg[~self.one_sided | (side > 0.0)]


def raycast(
    origin: npt.ArrayLike,
    directions: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray | None = None,
) -> np.ndarray:
    """Distance along each ray to the first segment or circle it hits.

    Every segment is two-sided here; see :func:`cast_beams` for the equations.

    Args:
        origin: ray origin, shape (2,) [m].
        directions: unit directions, shape (N, 2).
        segments: shape (M, 4) ``[ax, ay, bx, by]`` [m].
        circles: optional shape (K, 3) ``[cx, cy, r]`` [m].

    Returns:
        Shape (N,): the distance [m] to the first hit, ``+inf`` where nothing is hit.
    """
    ox, oy = np.asarray(origin, dtype=np.float64).reshape(2).tolist()
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    n = d.shape[0]
    trig = np.empty((4, n))
    trig[2:] = d.T
    cols = segment_columns(segments)
    circ = _circles(circles)
    out = np.empty(n)
    cast_beams(ox, oy, 1.0, 0.0, False, trig, cols, np.zeros(cols.shape[0], dtype=np.bool_),
               cols.shape[0], circ, circ.shape[0], _EMPTY_PARAMS, _NO_DRAWS, _NO_DRAWS, out)
    return out


class SimulatedLidar:
    """One microScan3-like scanner on the robot base.

    Args:
        mount: pose of the scanner in the base frame (and its name).
        fov_deg: field of view [deg], centred on the scanner's x axis (microScan3: 275).
        resolution_deg: angle between beams [deg] (microScan3: down to 0.1).
        range_min: readings below this are invalid (NaN) [m].
        range_max: no hit within this distance reads ``+inf`` [m].
        noise_std: 1-sigma Gaussian range noise [m].
        dropout_prob: probability that a beam is invalid (NaN) [-].
        rng: the random generator for noise and dropouts (seed it for repeatable runs).
            Each scan draws N standard normals (if ``noise_std > 0``), then N uniforms
            (if ``dropout_prob > 0``).

    Raises:
        ConfigurationError: a parameter is out of range.
    """

    def __init__(
        self,
        mount: LaserMount,
        *,
        fov_deg: float = 275.0,
        resolution_deg: float = 0.5,
        range_min: float = 0.1,
        range_max: float = 40.0,
        noise_std: float = 0.01,
        dropout_prob: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        if not 0.0 < fov_deg <= 360.0:
            raise ConfigurationError(f"SimulatedLidar fov_deg must be in (0, 360], got {fov_deg!r}")
        if not resolution_deg > 0.0:
            raise ConfigurationError(f"SimulatedLidar resolution_deg must be > 0, got {resolution_deg!r}")
        if not 0.0 <= range_min < range_max:
            raise ConfigurationError(
                f"SimulatedLidar needs 0 <= range_min < range_max, got {range_min!r}, {range_max!r} [m]"
            )
        if noise_std < 0.0 or not 0.0 <= dropout_prob <= 1.0:
            raise ConfigurationError(
                f"SimulatedLidar needs noise_std >= 0 and dropout_prob in [0, 1], got "
                f"{noise_std!r}, {dropout_prob!r}"
            )
        self.mount = mount
        n = round(fov_deg / resolution_deg) + 1
        self.angle_increment = math.radians(resolution_deg)
        self.angle_min = -0.5 * (n - 1) * self.angle_increment
        self.angles = self.angle_min + self.angle_increment * np.arange(n)
        # rows cos, sin of the bearings, then the world-frame directions of the last scan
        self._trig = np.empty((4, n))
        self._trig[0] = np.cos(self.angles)
        self._trig[1] = np.sin(self.angles)
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.noise_std = float(noise_std)
        self.dropout_prob = float(dropout_prob)
        self._params = np.array([self.range_min, self.range_max, self.noise_std, self.dropout_prob])
        self._noise = np.zeros(n)
        self._drop_u = np.zeros(n)
        self._out = np.empty(n)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        m = self.mount
        self._mount_floats = (float(m.x), float(m.y), float(m.yaw))

    @property
    def n_beams(self) -> int:
        return int(self.angles.shape[0])

    def pose_odom(self, base_pose: tuple[float, float, float]) -> tuple[float, float, float]:
        """The scanner's pose (x, y, yaw) in the world frame for a base pose (x, y, yaw)."""
        bx, by, byaw = base_pose
        c, s = math.cos(byaw), math.sin(byaw)
        mx, my, myaw = self._mount_floats
        return (bx + c * mx - s * my, by + s * mx + c * my, byaw + myaw)

    def true_ranges(self, base_pose: tuple[float, float, float], scene: RayScene) -> np.ndarray:
        """Noise-free distances along each beam, ``+inf`` for no hit, shape (N,) [m]."""
        lx, ly, lyaw = self.pose_odom(base_pose)
        cols, one, circ = scene.columns()
        out = np.empty(self._out.shape[0])
        cast_beams(lx, ly, math.cos(lyaw), math.sin(lyaw), True, self._trig, cols, one,
                   cols.shape[0], circ, circ.shape[0], _EMPTY_PARAMS, _NO_DRAWS, _NO_DRAWS, out)
        return out

    def scan(self, base_pose: tuple[float, float, float], scene: RayScene, stamp: float) -> Scan:
        """One scan taken at ``stamp`` [s] with the base at ``base_pose`` (x, y, yaw) in odom."""
        cols, one, circ = scene.columns()
        return self.scan_columns(base_pose, cols, one, cols.shape[0], circ, circ.shape[0], stamp)

    def scan_columns(self, base_pose: tuple[float, float, float], cols: np.ndarray,
                     one_sided: np.ndarray, m: int, circles: np.ndarray, k: int,
                     stamp: float) -> Scan:
        """:meth:`scan` against a scene given as :func:`cast_beams` reads it (the first
        ``m`` rows of ``cols`` and ``one_sided``, the first ``k`` of ``circles``)."""
        bx, by, byaw = base_pose
        c, s = math.cos(byaw), math.sin(byaw)
        mx, my, myaw = self._mount_floats
        lyaw = byaw + myaw
        if self.noise_std > 0.0:
            self.rng.standard_normal(out=self._noise)
        if self.dropout_prob > 0.0:
            self.rng.random(out=self._drop_u)
        out = self._out
        cast_beams(bx + c * mx - s * my, by + s * mx + c * my, math.cos(lyaw), math.sin(lyaw),
                   True, self._trig, cols, one_sided, m, circles, k, self._params, self._noise,
                   self._drop_u, out)
        # Scan copies the ranges into its own read-only array
        return Scan(
            ranges=out,
            angle_min=self.angle_min,
            angle_increment=self.angle_increment,
            range_min=self.range_min,
            range_max=self.range_max,
            stamp=stamp,
            frame_id=self.mount.name,
        )
