"""A rolling-window occupancy grid in the odometry frame, updated from laser scans.

Frames: scans arrive in their ``laser`` frames, :class:`~obstaware.LaserMount` places
each laser in the ``base`` frame, the base pose ``T_odom_base`` places the base in the
``odom`` frame, where the grid lives. The grid is axis-aligned with ``odom``, its cells
sit on the fixed lattice ``floor(p_odom / resolution)``, and the window is re-centred
on the base by whole cells as the base moves ("rolls"), so a static obstacle keeps its
cells while the robot drives.

Per-cell rule (one update = the scans of one cycle, all stamped with the update's
``stamp``):

1. **Marking.** A cell that holds at least one valid hit (see
   :mod:`obstaware.perception.scan`) no farther than ``obstacle_range`` from its laser
   gains one hit per update (however many beams or lasers hit it). If the cell's
   previous hit is older than ``hit_window``, the count restarts at 1. Hits inside the
   footprint grown by ``footprint_margin`` are never marked (the operator's legs); with
   ``footprint_margin >= resolution / sqrt(2)`` (the default) no cell whose centre lies
   in the footprint itself can therefore be marked. When the base moves, cells whose
   centre the footprint now covers lose their hits.
2. **Clearing** (ray tracing). For every cell holding hits and every laser, take the
   beam nearest in bearing to the cell centre (if the bearing is inside the scan's
   field of view, within half a beam step). The cell is cleared if its centre is
   nearer to the laser than ``min(range - clearing_margin, raytrace_range)`` for a hit,
   or ``min(range_max, raytrace_range)`` for a no-return (+inf) beam. Invalid beams
   (NaN, out of range) clear nothing. This is the inverse sensor model of an
   occupancy-grid mapper (Thrun, Burgard & Fox, *Probabilistic Robotics*, 2005,
   Sec. 9.2): evaluated per cell, it equals tracing every beam through the grid but
   costs O(cells with hits) instead of O(beams x cells along each beam). Cells hit in
   the same update are not cleared (marking wins), so a beam grazing a wall never
   erases the wall cells its neighbours hit.
3. **Decay.** A cell not hit for more than ``decay_time`` is forgotten.

A cell is an obstacle while its count is ``>= min_hits``. A single spurious return
therefore never makes an obstacle (with ``min_hits >= 2``), a person who walks away is
cleared by the beams that now pass through, and an obstacle that leaves the field of
view (occluded, behind the lasers' blind spots) is remembered for ``decay_time``.
A stamp earlier than the previous update's (a recording that loops) resets the grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon

from obstaware._jit import njit
from obstaware.errors import ConfigurationError, DataError
from obstaware.geometry.footprint import check_polygon
from obstaware.geometry.frames import Pose2D
from obstaware.perception._numeric import CABS_MODE, CMUL_FUSED, cabs, cmul
from obstaware.perception.config import PerceptionConfig
from obstaware.perception.scan import LaserMount, Scan

__all__ = ["RollingGrid", "check_scans"]

#: A stamp more than this far [s] before the last one resets the grid (a looping recording,
#: a restarted clock); smaller steps back (scanners not synchronised) are taken as "now".
BACKWARD_RESET = 1.0

_TWO_PI = 2.0 * math.pi
_NO_RANGES = np.empty(0)
_NO_RASTER = np.zeros(1, dtype=bool)


def _pose_tuple(base_pose: Any) -> tuple[float, float, float]:
    """(x, y, yaw) floats of a Pose2D or a 3-sequence; ConfigurationError otherwise."""
    if isinstance(base_pose, Pose2D):
        return (base_pose.x, base_pose.y, base_pose.yaw)
    try:
        x, y, yaw = base_pose
        x, y, yaw = float(x), float(y), float(yaw)
    except (TypeError, ValueError):
        p = Pose2D.from_any(base_pose, "base_pose")  # raises the standard message
        return (p.x, p.y, p.yaw)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
        raise ConfigurationError(f"base_pose must be finite (x, y, yaw), got {(x, y, yaw)!r}")
    return (x, y, yaw)


def check_scans(scans: Any) -> list[tuple[Scan, LaserMount]]:
    """Validate a sequence of ``(Scan, LaserMount)`` pairs; raise DataError naming the bad one."""
    if isinstance(scans, (str, bytes)) or not isinstance(scans, Sequence):
        try:
            scans = list(scans)
        except TypeError:
            raise DataError(
                f"scans must be a sequence of (Scan, LaserMount) pairs, got {type(scans).__name__}"
            ) from None
    out = []
    for i, item in enumerate(scans):
        try:
            scan, mount = item
        except (TypeError, ValueError):
            raise DataError(f"scans[{i}] must be a (Scan, LaserMount) pair, got {item!r:.80}") from None
        if not isinstance(scan, Scan) or not isinstance(mount, LaserMount):
            raise DataError(
                f"scans[{i}] must be a (Scan, LaserMount) pair, got "
                f"({type(scan).__name__}, {type(mount).__name__})"
            )
        out.append((scan, mount))
    return out


class _FootprintRaster:
    """A polygon rasterised once in the base frame, for O(1) point tests."""

    def __init__(self, polygon_base: Polygon, step: float) -> None:
        x0, y0, x1, y1 = polygon_base.bounds
        self.x0, self.y0, self.step = x0, y0, step
        nx = int(math.ceil((x1 - x0) / step)) + 1
        ny = int(math.ceil((y1 - y0) / step)) + 1
        xs = x0 + (np.arange(nx) + 0.5) * step
        ys = y0 + (np.arange(ny) + 0.5) * step
        gx, gy = np.meshgrid(xs, ys)
        self.mask = shapely.intersects_xy(polygon_base, gx.ravel(), gy.ravel()).reshape(ny, nx)
        self.nx, self.ny = nx, ny
        # One spare False cell at the end for points outside the raster.
        self.flat = np.append(self.mask.ravel(), False)

    def contains_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Which base-frame points (x, y) [m] lie in the polygon (to within step / 2)."""
        i = np.floor((x - self.x0) * (1.0 / self.step)).astype(np.int64)
        j = np.floor((y - self.y0) * (1.0 / self.step)).astype(np.int64)
        inside = (i.view(np.uint64) < self.nx) & (j.view(np.uint64) < self.ny)  # negatives wrap
        return self.flat[np.where(inside, j * self.nx + i, self.nx * self.ny)]


def _ray_intervals(origins: np.ndarray, units: np.ndarray, polygon: Polygon) -> tuple[np.ndarray, np.ndarray]:
    """Where each ray ``o + t u`` (t >= 0) runs inside ``polygon``, as range intervals.

    Args:
        origins, units: complex (B,) ray origins and unit directions (base frame).

    Returns:
        ``(lo, hi)``, each (K, B): ray b is inside the polygon for ``lo[k, b] <= t <=
        hi[k, b]`` for some k (padding intervals are empty: lo = inf, hi = -inf).
    """
    ring = np.asarray(polygon.exterior.coords)
    a = ring[:-1, 0] + 1j * ring[:-1, 1]
    e = (ring[1:, 0] + 1j * ring[1:, 1]) - a
    w = a[None, :] - origins[:, None]                       # (B, E)
    u = units[:, None]

    def cross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return p.real * q.imag - p.imag * q.real

    den = cross(u, e[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(w, e[None, :]) / den
        sp = cross(w, u) / den
    t = np.where((np.abs(den) > 1e-12) & (sp >= 0.0) & (sp < 1.0) & (t > 0.0), t, np.inf)
    t.sort(axis=1)
    # Pieces between consecutive crossings are wholly inside or outside: test each
    # piece's midpoint (no in/out parity, so a laser on the outline is no problem).
    n_rays = t.shape[0]
    edges = np.concatenate((np.zeros((n_rays, 1)), t), axis=1)      # (B, E + 1)
    start, end = edges[:, :-1], edges[:, 1:]
    finite = np.isfinite(end)
    mid = np.where(finite, 0.5 * (start + end), 0.0)
    p = origins[:, None] + mid * units[:, None]
    inside = finite & shapely.contains_xy(polygon, p.real, p.imag)
    k_max = int(inside.sum(axis=1).max()) if inside.size else 0
    lo = np.full((k_max, n_rays), np.inf)
    hi = np.full((k_max, n_rays), -np.inf)
    for b in np.flatnonzero(inside.any(axis=1)):
        pieces = np.flatnonzero(inside[b])
        lo[: pieces.size, b] = start[b, pieces]
        hi[: pieces.size, b] = end[b, pieces]
    return lo, hi


def _polygon_of(footprint_base: Any) -> Polygon:
    if hasattr(footprint_base, "polygon") and isinstance(footprint_base.polygon, Polygon):
        return footprint_base.polygon  # a Footprint already expressed in the base frame
    return check_polygon(footprint_base, "footprint_base [m]")


class RollingGrid:
    """Rolling-window occupancy grid centred on the robot, in the odom frame.

    Args:
        config: grid parameters (``PerceptionConfig()`` when omitted).
        footprint_base: the footprint outline in the **base** frame (shapely Polygon or
            (N, 2) array [m]); hits within it grown by ``config.footprint_margin`` are
            never marked, cells whose centre it covers lose their hits. None: no footprint.

    Layout: arrays have shape ``(n, n)`` with ``n = grid_size / resolution``, indexed
    ``[row, col]``; row = y, col = x. Cell ``(row, col)`` covers
    ``[(origin_index[0] + col) * res, ... + res)`` in x (likewise y) in the odom frame.
    The base is in cell ``(n // 2, n // 2)`` after every update.
    """

    def __init__(self, config: PerceptionConfig | None = None, footprint_base: Any = None) -> None:
        cfg = config if config is not None else PerceptionConfig()
        if not isinstance(cfg, PerceptionConfig):
            raise ConfigurationError(f"RollingGrid config must be a PerceptionConfig, got {type(config).__name__}")
        self.config = cfg
        n = cfg.n_cells
        self._n = n
        self._res = float(cfg.resolution)
        self._hits = np.zeros((n, n), dtype=np.uint8)
        self._last = np.full((n, n), -np.inf, dtype=np.float64)
        self._raster: _FootprintRaster | None = None
        self.footprint_base: Polygon | None = None
        self.footprint_grown: Polygon | None = None
        if footprint_base is not None:
            poly = _polygon_of(footprint_base)
            self.footprint_base = poly
            self.footprint_grown = (poly.buffer(cfg.footprint_margin, join_style="mitre")
                                    if cfg.footprint_margin > 0 else poly)
            self._raster = _FootprintRaster(poly, self._res / 4.0)
            x0, y0, x1, y1 = poly.bounds
            self._fp_circle = (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * math.hypot(x1 - x0, y1 - y0) + 1e-9)
        self._origin_index: tuple[int, int] | None = None
        self._stamp: float | None = None
        self._T_odom_base: Pose2D | None = None
        self._pose: tuple[float, float, float] | None = None
        self._occupied_flat = np.empty(0, dtype=np.int64)
        self._hit_now = np.zeros(n * n + 1, dtype=bool)  # + a spare slot for off-grid hits
        # Cell centres in grid-local metres (origin at the corner of cell (0, 0)).
        self._centres = (np.arange(n) + 0.5) * self._res
        # Scratch of the kernels: two evidence buffers (the current cells holding hits and
        # the next), obstacle cells, cells hit now, candidates, values of rolled cells.
        # (rows _W_*; one array, as each kernel argument costs a few hundred ns to pass).
        self._work = np.empty((6, n * n), dtype=np.int64)
        self._ev_row = _W_EV_A  # the row holding the cells with hits
        # The kernel's constants (entries _C_*), then the cell centres along a row or
        # column, grid-local [m].
        self._consts = np.zeros(_C_CENTRES + n)
        self._consts[_C_CENTRES:] = self._centres
        c = self._consts
        c[_C_N], c[_C_MIN_HITS], c[_C_HIT_WINDOW], c[_C_DECAY] = n, cfg.min_hits, cfg.hit_window, cfg.decay_time
        c[_C_MARGIN], c[_C_RAYTRACE] = cfg.clearing_margin, cfg.raytrace_range
        c[_C_FUSED], c[_C_CABS] = CMUL_FUSED, CABS_MODE
        c[_C_RADIUS] = -1.0
        if self._raster is not None:
            r = self._raster
            c[_C_RADIUS] = self._fp_circle[2]
            c[_C_RX0], c[_C_RY0], c[_C_RINV], c[_C_RNX], c[_C_RNY] = r.x0, r.y0, 1.0 / r.step, r.nx, r.ny
        self._roll_hits = np.empty(n * n, dtype=np.uint8)
        self._roll_last = np.empty(n * n, dtype=np.float64)
        self._geo_cache: dict[tuple[Any, ...], _ScanGeometry] = {}
        self._evidence: np.ndarray | None = None  # cells with hits after the last update
        self._fp_pose: tuple[float, float, float] | None = None

    # -- state ---------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (n, n)."""
        return (self._n, self._n)

    @property
    def resolution(self) -> float:
        """Cell size [m]."""
        return self._res

    @property
    def origin_index(self) -> tuple[int, int]:
        """Lattice index (ix, iy) of cell (row 0, col 0); (0, 0) before the first update."""
        return self._origin_index if self._origin_index is not None else (0, 0)

    @property
    def origin(self) -> tuple[float, float]:
        """Odom coordinates [m] of the lower-left corner of cell (0, 0)."""
        ix, iy = self.origin_index
        return (ix * self._res, iy * self._res)

    @property
    def stamp(self) -> float | None:
        """Stamp [s] of the last update (None before the first)."""
        return self._stamp

    @property
    def T_odom_base(self) -> Pose2D | None:
        """Base pose of the last update (None before the first)."""
        if self._T_odom_base is None and self._pose is not None:
            self._T_odom_base = Pose2D(*self._pose)
        return self._T_odom_base

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """``(x, y, yaw)`` of the base at the last update (None before the first)."""
        return self._pose

    @property
    def hits(self) -> np.ndarray:
        """Read-only view of the per-cell hit counts (saturated at ``min_hits``), (n, n)."""
        v = self._hits.view()
        v.setflags(write=False)
        return v

    @property
    def last_hit(self) -> np.ndarray:
        """Read-only view of the per-cell time of the last hit [s] (-inf: none), (n, n)."""
        v = self._last.view()
        v.setflags(write=False)
        return v

    def occupied_mask(self) -> np.ndarray:
        """Obstacle cells, bool (n, n) (a new array)."""
        m = np.zeros(self._n * self._n, dtype=bool)
        m[self._occupied_flat] = True
        return m.reshape(self._n, self._n)

    def occupied_flat(self) -> np.ndarray:
        """Row-major indices ``row * n + col`` of the obstacle cells, increasing, (M,)."""
        return self._occupied_flat

    def occupied_cells(self) -> np.ndarray:
        """(row, col) of the obstacle cells in row-major order, int (M, 2)."""
        return np.column_stack(np.divmod(self._occupied_flat, self._n))

    def cell_centres(self, flat: npt.ArrayLike) -> np.ndarray:
        """Odom coordinates [m] of the centres of cells given by row-major index, (M, 2)."""
        rows, cols = np.divmod(np.asarray(flat, dtype=np.int64), self._n)
        ix, iy = self.origin_index
        return np.column_stack(((cols + ix + 0.5) * self._res, (rows + iy + 0.5) * self._res))

    def occupied_points(self) -> np.ndarray:
        """Odom coordinates [m] of the obstacle cell centres, row-major order, (M, 2)."""
        return self.cell_centres(self._occupied_flat)

    def reset(self) -> None:
        """Forget every cell, the window position and the last stamp."""
        self._hits[:] = 0
        self._last[:] = -np.inf
        self._origin_index = None
        self._stamp = None
        self._T_odom_base = None
        self._pose = None
        self._occupied_flat = np.empty(0, dtype=np.int64)
        self._evidence = None
        self._fp_pose = None

    # -- update ----------------------------------------------------------------------------

    def update(self, scans: Sequence[tuple[Scan, LaserMount]], base_pose: Pose2D | npt.ArrayLike,
               stamp: float) -> None:
        """Roll the window to the base, then mark, clear and decay cells.

        Args:
            scans: ``(Scan, LaserMount)`` pairs, the lasers' scans of this cycle.
            base_pose: ``T_odom_base`` as a Pose2D or (x [m], y [m], yaw [rad]).
            stamp: time of the update [s].

        Raises:
            DataError: a scan pair or the stamp is malformed.
            ConfigurationError: the base pose is malformed.
        """
        pairs = check_scans(scans)
        x, y, yaw = _pose_tuple(base_pose)
        try:
            t = float(stamp)
        except (TypeError, ValueError):
            raise DataError(f"stamp must be a number [s], got {stamp!r}") from None
        if not math.isfinite(t):
            raise DataError(f"stamp must be finite [s], got {t!r}")
        if self._stamp is not None and t < self._stamp:
            if t < self._stamp - BACKWARD_RESET:
                self.reset()  # time went far back: a looping recording or a restarted clock
            else:
                # unsynchronised scanners stamp a little out of order (0.4 ms in the shared
                # front/rear bag): keep the grid and treat the scan as "now"
                t = self._stamp
        res = self._res
        if self._evidence is None:  # first update or after reset(): find the cells with hits
            ev = np.flatnonzero(self._hits.reshape(-1) != 0)
            self._work[self._ev_row, :ev.size] = ev
            self._evidence = self._work[self._ev_row, :ev.size]
        rolled = self._roll(x, y)
        self._stamp = t
        self._pose = (x, y, yaw)
        ix, iy = self.origin_index
        # T_odom_base with translation in grid-local metres (origin: corner of cell (0, 0)).
        c, s = math.cos(yaw), math.sin(yaw)
        tx, ty = x - ix * res, y - iy * res
        if pairs:
            geo = self._geometry(pairs)
            # always into the cycle's own buffer, also for one laser: a scan's ranges may be
            # read-only, which numba types differently (a second compilation mid-run)
            r_all = np.concatenate([p[0].ranges for p in pairs], out=geo.r_buf)
            shift = geo.shift
            k = complex(c, s) / res
            b = complex(tx / res + shift, ty / res + shift)
        else:
            geo, r_all, shift, k, b = _NO_SCANS, _NO_RANGES, 0, 0j, 0j
        raster = self._raster
        if raster is not None:
            check_fp = rolled or self._fp_pose != (x, y, yaw)
            fx, fy, _ = self._fp_circle
            fz = complex(tx + c * fx - s * fy, ty + s * fx + c * fy)  # circle centre, grid-local
            raster_flat = raster.flat
        else:
            check_fp, fz, raster_flat = False, 0j, _NO_RASTER
        self._fp_pose = (x, y, yaw)
        row = self._ev_row
        n_ev, n_occ = _grid_step(
            self._hits.reshape(-1), self._last.reshape(-1), self._hit_now, self._work, row,
            self._evidence.shape[0], self._consts, r_all, geo.beams, geo.fp, geo.lasers, raster_flat, t,
            k.real, k.imag, b.real, b.imag, shift, yaw, tx, ty, check_fp, fz.real, fz.imag, c, s)
        self._ev_row = row = _W_EV_A + _W_EV_B - row
        self._evidence = self._work[row, :n_ev]
        self._occupied_flat = self._work[_W_OCC, :n_occ].copy()
        self._T_odom_base = None  # built on demand

    def _geometry(self, pairs: list[tuple[Scan, LaserMount]]) -> _ScanGeometry:
        key = tuple([(sc.ranges.shape[0], sc.angle_min, sc.angle_increment, sc.range_min, sc.range_max,
                      m.x, m.y, m.yaw) for sc, m in pairs])
        geo = self._geo_cache.get(key)
        if geo is None:
            if len(self._geo_cache) >= 8:
                self._geo_cache.clear()
            geo = _ScanGeometry(pairs, self.config, self.footprint_grown)
            # Hit points in grid-local cells are shifted by n so truncation is floor, unless
            # every markable hit lies at least a cell inside the window (the base is in its
            # centre cell; the default configuration): then coordinates are already positive.
            geo.shift = 0 if geo.marks_inside(self._n, self._res) else self._n
            self._geo_cache[key] = geo
        return geo

    def _roll(self, x: float, y: float) -> bool:
        """Re-centre the window on the base at (x, y) by whole cells; True if it moved."""
        n, res = self._n, self._res
        want = (int(math.floor(x / res)) - n // 2, int(math.floor(y / res)) - n // 2)
        if self._origin_index is None:
            self._origin_index = want
            return True
        sx, sy = want[0] - self._origin_index[0], want[1] - self._origin_index[1]
        if sx == 0 and sy == 0:
            return False
        self._origin_index = want
        if abs(sx) >= n or abs(sy) >= n:
            self._hits[:] = 0
            self._last[:] = -np.inf
            self._evidence = self._work[self._ev_row, :0]
            return True
        # new[row, col] = old[row + sy, col + sx]: only the cells holding hits (all others
        # are 0 / -inf) move; those that leave the window are dropped.
        ev = self._evidence
        assert ev is not None
        m = _roll_cells(self._hits.reshape(-1), self._last.reshape(-1), ev, n, sx, sy,
                        self._roll_hits, self._roll_last)
        self._evidence = ev[:m]
        return True


# -- compiled kernels ------------------------------------------------------------------------

# Rows of _ScanGeometry.beams (per beam), columns of .lasers (per laser; the last three:
# the kernel's per-update values), rows of RollingGrid._work, entries of RollingGrid._consts.
_B_UNIT_RE, _B_UNIT_IM, _B_OFF_RE, _B_OFF_IM, _B_LO, _B_HI = range(6)
(_L_MOUNT_RE, _L_MOUNT_IM, _L_BEARING0, _L_SWEEP, _L_HALF_STEP, _L_INV_STEP, _L_START, _L_N_BEAMS,
 _L_RANGE_MIN, _L_RANGE_MAX, _L_INF_REACH, _L_LZ_RE, _L_LZ_IM, _L_EDGE0) = range(14)
_W_EV_A, _W_EV_B, _W_OCC, _W_CELLS, _W_CAND, _W_ROWS = range(6)
(_C_N, _C_MIN_HITS, _C_HIT_WINDOW, _C_DECAY, _C_MARGIN, _C_RAYTRACE, _C_FUSED, _C_CABS, _C_RADIUS,
 _C_RX0, _C_RY0, _C_RINV, _C_RNX, _C_RNY, _C_CENTRES) = range(15)


@njit
def _grid_step(hits, last, hit_now, work, ev_row, n_ev, consts, r, beams, fp, lasers, raster, t, kr, ki, br, bi,
               shift, yaw, tx, ty, check_fp, fzr, fzi, c, s):  # pragma: no cover - compiled
    """Marking, footprint wipe, clearing and decay of one update (see the module docstring).

    Arrays are row-major flat: ``hits`` (n*n,) uint8, ``last`` (n*n,) [s], ``hit_now``
    (n*n + 1,) bool, all False on entry and exit, ``raster`` the footprint raster's
    cells. ``work`` (6, n*n) int64: row ``ev_row`` (``_W_EV_A`` or ``_W_EV_B``) holds in
    its first ``n_ev`` entries the cells holding hits, increasing; the other rows are
    scratch. ``consts``: the grid's constants (entries ``_C_*``). ``r`` (B,) ranges [m] of
    all beams; ``beams`` (6, B) and ``lasers`` (L, 14) the scan geometry (rows ``_B_*``,
    columns ``_L_*``, the last three scratch); ``fp`` (2, K, B) the beams' range
    intervals inside the grown footprint. A hit maps to grid-local cells as
    ``(r unit + offset) (kr + i ki) + (br + i bi)``, shifted by ``shift`` cells; the
    base's pose is ``(tx, ty, yaw)`` grid-local, c, s its cosine and sine; with
    ``check_fp`` the cells under the footprint (circle centre fzr, fzi) are wiped.

    Returns:
        ``(E', M)``: the cells holding hits now in ``work[_W_EV_A + _W_EV_B - ev_row, :E']``
        and the obstacle cells (``hits >= min_hits``) in ``work[_W_OCC, :M]``, both
        increasing.
    """
    ev = work[ev_row, :n_ev]
    ev_out = work[_W_EV_A + _W_EV_B - ev_row]
    occ_out = work[_W_OCC]
    cells = work[_W_CELLS]
    cand = work[_W_CAND]
    row_count = work[_W_ROWS]
    n = int(consts[_C_N])
    centres = consts[_C_CENTRES:]
    min_hits = int(consts[_C_MIN_HITS])
    hit_window = consts[_C_HIT_WINDOW]
    decay_time = consts[_C_DECAY]
    margin = consts[_C_MARGIN]
    raytrace_range = consts[_C_RAYTRACE]
    fused = consts[_C_FUSED] != 0.0
    cabs_mode = int(consts[_C_CABS])
    radius = consts[_C_RADIUS]
    rx0 = consts[_C_RX0]
    ry0 = consts[_C_RY0]
    rinv = consts[_C_RINV]
    rnx = int(consts[_C_RNX])
    rny = int(consts[_C_RNY])
    fp_lo = fp[0]
    fp_hi = fp[1]
    # 1. cells hit now, deduplicated through hit_now.
    nc = 0
    for j in range(r.shape[0]):
        rj = r[j]
        if not (rj >= beams[_B_LO, j] and rj <= beams[_B_HI, j]):  # NaN fails too
            continue
        inside_fp = False
        for q in range(fp_lo.shape[0]):
            if rj >= fp_lo[q, j] and rj <= fp_hi[q, j]:
                inside_fp = True
                break
        if inside_fp:
            continue
        zr = rj * beams[_B_UNIT_RE, j] + beams[_B_OFF_RE, j]
        zi = rj * beams[_B_UNIT_IM, j] + beams[_B_OFF_IM, j]
        zr, zi = cmul(zr, zi, kr, ki, fused)
        col = int(zr + br) - shift  # truncation: floor for the positive shifted values
        row = int(zi + bi) - shift
        if col < 0 or col >= n or row < 0 or row >= n:
            continue
        cell = row * n + col
        if not hit_now[cell]:
            hit_now[cell] = True
            cells[nc] = cell
            occ_out[nc] = row  # (scratch until the end)
            nc += 1
    _sort_cells(cells, nc, occ_out, n, row_count, ev_out)

    # 2. footprint wipe, clearing and decay of the cells holding hits not hit now.
    ncand = 0
    for i in range(ev.shape[0]):
        e = ev[i]
        if not hit_now[e]:
            cand[ncand] = e
            ncand += 1
    n_lasers = lasers.shape[0] if r.shape[0] > 0 else 0
    for q in range(n_lasers):
        # laser origins (grid-local) and the bearing of each beam 0's lower edge
        pr, pi = cmul(c, s, lasers[q, _L_MOUNT_RE], lasers[q, _L_MOUNT_IM], fused)
        lasers[q, _L_LZ_RE] = tx + pr
        lasers[q, _L_LZ_IM] = ty + pi
        lasers[q, _L_EDGE0] = (yaw + lasers[q, _L_BEARING0]) * lasers[q, _L_SWEEP] - lasers[q, _L_HALF_STEP]
    m = 0
    inv_n = 1.0 / n
    for i in range(ncand):
        e = cand[i]
        row = int((e + 0.5) * inv_n)  # e // n (exact: the error is far below 0.5 / n)
        cx = centres[e - row * n]
        cy = centres[row]
        wiped_fp = False
        if check_fp and cabs(cx - fzr, cy - fzi, cabs_mode) <= radius:
            # centre in the footprint (base frame: R^T (p - t)), through the raster
            px = cx - tx
            py = cy - ty
            gi = math.floor((c * px + s * py - rx0) * rinv)
            gj = math.floor((c * py - s * px - ry0) * rinv)
            if 0 <= gi < rnx and 0 <= gj < rny and raster[gj * rnx + gi]:
                hits[e] = 0
                last[e] = -np.inf
                wiped_fp = True
        wipe = (t - last[e]) > decay_time
        for q in range(n_lasers):
            if wipe:
                break
            dzr = cx - lasers[q, _L_LZ_RE]
            dzi = cy - lasers[q, _L_LZ_IM]
            dist = cabs(dzr, dzi, cabs_mode)
            if not dist < raytrace_range:
                continue  # beyond every reach of this laser
            # beam index: floor((bearing - lower edge of beam 0) / step) in [0, 2 pi / step)
            bearing = math.atan2(dzi, dzr) * lasers[q, _L_SWEEP] - lasers[q, _L_EDGE0]
            kb = int(_mod_two_pi(bearing) * lasers[q, _L_INV_STEP])
            if kb >= lasers[q, _L_N_BEAMS]:
                continue  # outside the field of view
            rk = r[int(lasers[q, _L_START]) + kb]
            if rk >= lasers[q, _L_RANGE_MIN] and rk <= lasers[q, _L_RANGE_MAX]:
                reach = min(rk - margin, raytrace_range)
            elif rk == np.inf:
                reach = lasers[q, _L_INF_REACH]
            else:
                continue  # NaN, below range_min or above range_max: clears nothing
            wipe = dist < reach
        if wipe:
            hits[e] = 0
            last[e] = -np.inf
        elif not wiped_fp:
            cand[m] = e  # kept
            m += 1

    # 3. marking, then the kept cells and the cells hit now merged in order.
    for i in range(nc):
        e = cells[i]
        hit_now[e] = False
        if (t - last[e]) <= hit_window:
            h = int(hits[e]) + 1  # (no uint8 wrap-around at min_hits = 255)
            hits[e] = min(h, min_hits)
        else:
            hits[e] = 1
        last[e] = t
    a = 0
    b = 0
    k = 0
    n_occ = 0
    while a < m or b < nc:
        if b >= nc or (a < m and cand[a] < cells[b]):
            e = cand[a]
            a += 1
        else:
            e = cells[b]
            b += 1
        ev_out[k] = e
        k += 1
        if hits[e] >= min_hits:
            occ_out[n_occ] = e
            n_occ += 1
    return k, n_occ


@njit
def _sort_cells(cells, nc, rows, n, row_count, tmp):  # pragma: no cover - compiled
    """Sort ``cells[:nc]`` (row-major flat indices in rows ``rows[:nc]`` of an (n, n) grid)
    in place: a counting sort by row, then an insertion sort within each row (a few cells)."""
    row_count[:] = 0
    for i in range(nc):
        row_count[rows[i] + 1] += 1
    for i in range(n):
        row_count[i + 1] += row_count[i]
    for i in range(nc):
        r = rows[i]
        tmp[row_count[r]] = cells[i]
        row_count[r] += 1
    # row_count[r] is now the end of row r's run (and the start of row r + 1's)
    lo = 0
    for r in range(n):
        hi = row_count[r]
        for i in range(lo + 1, hi):
            v = tmp[i]
            j = i - 1
            while j >= lo and tmp[j] > v:
                tmp[j + 1] = tmp[j]
                j -= 1
            tmp[j + 1] = v
        lo = hi
    cells[:nc] = tmp[:nc]


@njit
def _mod_two_pi(a):  # pragma: no cover - compiled
    """``a % (2 pi)`` (Python's float modulo, as ``np.mod``), fast for a in [-2 pi, 4 pi)."""
    if 0.0 <= a < _TWO_PI:
        return a
    if -_TWO_PI <= a < 0.0:
        return a + _TWO_PI  # fmod(a, 2 pi) = a, then Python's sign fix (+ 2 pi, rounded)
    if _TWO_PI <= a < 2.0 * _TWO_PI:
        return a - _TWO_PI  # fmod is exact here (Sterbenz), and positive
    return a % _TWO_PI


@njit
def _roll_cells(hits, last, ev, n, sx, sy, tmp_hits, tmp_last):  # pragma: no cover - compiled
    """Move the cells ``ev`` (increasing, row-major flat) holding hits by (-sx, -sy) cells:
    ``new[row, col] = old[row + sy, col + sx]``; cells leaving the window are dropped, every
    other cell stays 0 / -inf. Rewrites ``ev`` in place and returns its new length."""
    m = ev.shape[0]
    for i in range(m):
        e = ev[i]
        tmp_hits[i] = hits[e]
        tmp_last[i] = last[e]
        hits[e] = 0
        last[e] = -np.inf
    k = 0
    for i in range(m):
        e = ev[i]
        row = e // n - sy
        col = e % n - sx
        if 0 <= row < n and 0 <= col < n:
            f = row * n + col
            hits[f] = tmp_hits[i]
            last[f] = tmp_last[i]
            ev[k] = f  # k <= i: in place, order kept
            k += 1
    return k



class _ScanGeometry:
    """What depends only on the lasers' beam layout and mounts, computed once.

    Beams of all lasers are concatenated in the order of the scans; per-beam arrays
    have shape (B,), per-laser arrays shape (L,).
    """

    start: np.ndarray
    shift: int
    beams: np.ndarray
    lasers: np.ndarray
    fp: np.ndarray

    def __init__(self, pairs: list[tuple[Scan, LaserMount]], cfg: PerceptionConfig,
                 footprint: Polygon | None) -> None:
        units, offsets, los, his = [], [], [], []
        self.start = np.zeros(len(pairs), dtype=np.int64)
        pos = 0
        for i, (scan, mount) in enumerate(pairs):
            units.append(np.exp(1j * (scan.angles + mount.yaw)))
            offsets.append(np.full(len(scan), complex(mount.x, mount.y)))
            los.append(np.full(len(scan), scan.range_min))
            his.append(np.full(len(scan), min(scan.range_max, cfg.obstacle_range)))
            self.start[i] = pos
            pos += len(scan)
        self.unit_base = np.concatenate(units)  # beam directions in the base frame, complex
        self.offset_base = np.concatenate(offsets)  # laser origins in the base frame, complex
        self.mark_lo = np.concatenate(los)  # marking interval of each beam [m]
        self.mark_hi = np.concatenate(his)
        # Range intervals of each beam inside the grown footprint (hits there: not marked).
        # An interval reaching below the marking range's lower end (the laser sits in
        # the footprint: the usual case) just raises that end; only the rest are tested
        # at run time.
        self.fp_lo: np.ndarray = np.empty((0, pos))
        self.fp_hi: np.ndarray = np.empty((0, pos))
        if footprint is not None:
            lo, hi = _ray_intervals(self.offset_base, self.unit_base, footprint)
            for k in range(lo.shape[0]):  # intervals are in increasing order along each beam
                low = lo[k] <= self.mark_lo
                self.mark_lo = np.where(low, np.maximum(self.mark_lo, np.nextafter(hi[k], np.inf)), self.mark_lo)
                lo[k, low], hi[k, low] = np.inf, -np.inf
            keep = np.isfinite(lo).any(axis=1)
            self.fp_lo, self.fp_hi = lo[keep], hi[keep]
        # Per-laser constants for the clearing kernel (columns _L_*).
        self.lasers = np.array([
            (m.x, m.y, m.yaw + sc.angle_min, math.copysign(1.0, sc.angle_increment),
             0.5 * abs(sc.angle_increment), 1.0 / abs(sc.angle_increment), start, len(sc),
             sc.range_min, sc.range_max, min(sc.range_max, cfg.raytrace_range), 0.0, 0.0, 0.0)
            for (sc, m), start in zip(pairs, self.start.tolist())], dtype=np.float64).reshape(-1, 14)
        # Per-beam constants for the marking kernel (rows _B_*).
        self.beams = np.ascontiguousarray(np.stack((
            self.unit_base.real, self.unit_base.imag, self.offset_base.real, self.offset_base.imag,
            self.mark_lo, self.mark_hi)))
        self.fp = np.ascontiguousarray(np.stack((self.fp_lo, self.fp_hi)))  # (2, K, B)
        self.r_buf = np.empty(pos)  # this cycle's ranges of all lasers, concatenated
        # Farthest a markable hit can be from the base [m] (laser offset + marking range).
        markable = self.mark_lo <= self.mark_hi
        self.mark_reach = float(np.max(np.abs(self.offset_base[markable]) + self.mark_hi[markable])) \
            if markable.any() else 0.0

    def marks_inside(self, n: int, res: float) -> bool:
        """Whether every markable hit falls at least one cell inside an (n, n) window of
        ``res`` cells whose centre cell ``(n // 2, n // 2)`` holds the base."""
        reach_cells = self.mark_reach / res + 1.0
        return reach_cells <= n // 2 and reach_cells <= n - n // 2 - 1


class _NoScans:
    """The scan geometry of an update without scans: no beams, no lasers."""

    beams = np.empty((6, 0))
    fp = np.empty((2, 0, 0))
    lasers = np.empty((0, 14))


_NO_SCANS: Any = _NoScans()
