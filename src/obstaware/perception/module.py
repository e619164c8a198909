"""The Obstacle Warning Module: laser scans and odometry in, one belt alert out.

Pipeline of one :meth:`ObstacleWarningModule.update` (paper Sec. III-B, Fig. 2), with
the frame each stage works in:

1. ``grid``: :class:`~obstaware.RollingGrid` marks, clears and decays cells from the
   scans (laser frames) at the base pose (odom frame).
2. ``clustering``: exact grid DBSCAN of the obstacle cells (odom frame lattice).
3. ``polygons``: cells within ``polygon_range`` of the footprint, reduced per
   ``hull_point_spacing`` block, moved to the footprint (operator) frame; one concave
   hull per cluster.
4. ``warning``: :class:`~obstaware.ObstacleWarner` runs Algorithm 1 on the polygons.

The returned :class:`~obstaware.Alert` carries the polygons (footprint frame) and the
wall time of each stage in ``timings`` [s] (keys ``grid``, ``clustering``,
``polygons``, ``warning``, ``total``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from obstaware._jit import njit
from obstaware.config import WarningConfig
from obstaware.errors import ConfigurationError
from obstaware.geometry.footprint import PAPER_T_BASE_FOOTPRINT, Footprint
from obstaware.geometry.frames import Pose2D
from obstaware.perception._numeric import CMUL_FUSED, cmul
from obstaware.perception.clustering import GridDBSCAN
from obstaware.perception.config import PerceptionConfig
from obstaware.perception.grid import RollingGrid
from obstaware.perception.polygons import KEEP_WHOLE, grouped_hulls
from obstaware.perception.scan import LaserMount, Scan
from obstaware.warning.alert import Alert
from obstaware.warning.warner import ObstacleWarner

__all__ = ["ObstacleWarningModule"]


# Alert is a frozen dataclass without __slots__, __post_init__ or InitVars: setting two
# fields in its __dict__ gives what dataclasses.replace would build, at a fraction of the
# cost (well under 1 vs 8 us here). Falls back to dataclasses.replace if that changes.
_PLAIN_ALERT = (not hasattr(Alert, "__post_init__") and not hasattr(Alert, "__slots__")
                and all(f.init for f in dataclasses.fields(Alert)) and hasattr(Alert(), "__dict__"))


def _with_outputs(alert: Alert, polygons: tuple[Any, ...], timings: dict[str, float]) -> Alert:
    """``dataclasses.replace(alert, polygons=polygons, timings=timings)`` for an alert that
    nothing else refers to yet (the warner's fresh one): its two fields are set in place."""
    if not _PLAIN_ALERT or type(alert) is not Alert:
        return dataclasses.replace(alert, polygons=polygons, timings=timings)
    d = alert.__dict__
    d["polygons"] = polygons
    d["timings"] = timings
    return alert


class ObstacleWarningModule:
    """Scans -> rolling grid -> DBSCAN -> concave hulls -> Algorithm 1 -> Alert.

    Args:
        footprint: the expanded footprint (robot + carried object + operator) in the
            footprint (operator) frame; a :class:`~obstaware.Footprint`, a shapely
            Polygon or an (N, 2) vertex array [m].
        config: warning parameters (paper defaults when omitted).
        perception: grid, clustering and polygon parameters (defaults when omitted).
        T_base_footprint: pose of the footprint frame in the robot base frame (in the
            paper the operator stands 1.175 m in front of the base centre, facing it).

    Raises:
        ConfigurationError: a parameter is invalid, e.g. ``perception.polygon_range``
            shorter than ``config.d_max`` (obstacles that should warn would be dropped).
    """

    def __init__(
        self,
        footprint: Footprint | Any,
        config: WarningConfig | None = None,
        perception: PerceptionConfig | None = None,
        T_base_footprint: Pose2D | npt.ArrayLike = PAPER_T_BASE_FOOTPRINT,
    ) -> None:
        self.config = config if config is not None else WarningConfig()
        self.perception = perception if perception is not None else PerceptionConfig()
        if not isinstance(self.perception, PerceptionConfig):
            raise ConfigurationError(
                f"perception must be a PerceptionConfig, got {type(perception).__name__}"
            )
        if not isinstance(footprint, Footprint):
            footprint = Footprint(footprint, n_points=self.config.n_footprint_points)
        pr = self.perception.polygon_range
        if pr is not None and pr < self.config.d_max:
            raise ConfigurationError(
                f"perception.polygon_range (={pr}) must be at least warning d_max (={self.config.d_max}) "
                f"[m], or obstacles within d_max would give no polygon; raise it or set it to None"
            )
        self.warner = ObstacleWarner(footprint, self.config)
        self.footprint = self.warner.footprint
        self.T_base_footprint = Pose2D.from_any(T_base_footprint, "T_base_footprint")
        fp_base = self.T_base_footprint.apply(np.asarray(self.footprint.polygon.exterior.coords))
        self._grid = RollingGrid(self.perception, fp_base)
        self._dbscan = GridDBSCAN(self._grid.shape, self.perception.eps_cells, self.perception.min_samples)
        self._labels = np.empty(0, dtype=np.int64)
        x0, y0, x1, y1 = self.footprint.bounds
        self._box = (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0))
        # Blocks of block x block cells for hull_point_spacing, fixed on the odom lattice.
        cfg = self.perception
        self._block = max(1, int(round(cfg.hull_point_spacing / cfg.resolution)))
        nb = -(-self._grid.shape[0] // self._block) + 1
        self._n_blocks = nb * nb
        self._range = -1.0 if cfg.polygon_range is None else float(cfg.polygon_range)
        cells = self._grid.shape[0] * self._grid.shape[1]
        self._pts = np.empty((2 * cells, 2))  # hull points (a lone point twice) and their groups
        self._groups = np.empty(2 * cells, dtype=np.intp)
        self._scratch = (np.empty(cells), np.empty(cells), np.empty(cells), np.empty(cells, dtype=np.int64),
                         np.empty(cells, dtype=np.int64), np.empty(cells, dtype=np.int64),
                         np.empty(cells + 2, dtype=np.int64))
        self._best = np.full(self._n_blocks, -1, dtype=np.int64)
        self._touched = np.empty(self._n_blocks, dtype=np.int64)
        # The last polygon stage's input (window origin, base pose, cells, labels) and
        # output: the same input gives the same polygons (a standing robot), so they
        # are reused instead of recomputed.
        self._poly_key: tuple[Any, ...] | None = None
        self._poly_in: tuple[np.ndarray, np.ndarray] | None = None
        self._poly_out: tuple[Any, ...] = ()
        self._poly_arr = _NO_POLYGONS

    @property
    def grid(self) -> RollingGrid:
        """The rolling occupancy grid (odom frame)."""
        return self._grid

    @property
    def cluster_labels(self) -> np.ndarray:
        """DBSCAN label of each cell of ``grid.occupied_flat()`` at the last update (-1: noise)."""
        return self._labels

    def reset(self) -> None:
        """Forget the grid and Algorithm 1's previous region."""
        self._grid.reset()
        self.warner.reset()
        self._labels = np.empty(0, dtype=np.int64)
        self._poly_key = self._poly_in = None
        self._poly_out = ()
        self._poly_arr = _NO_POLYGONS

    def update(self, scans: Sequence[tuple[Scan, LaserMount]], base_pose: Pose2D | npt.ArrayLike,
               stamp: float) -> Alert:
        """Run the whole pipeline on the scans of one cycle.

        Args:
            scans: ``(Scan, LaserMount)`` pairs (laser frames; mounts in the base frame).
            base_pose: ``T_odom_base``: Pose2D or (x [m], y [m], yaw [rad]) of the base
                in the odom frame.
            stamp: time of the cycle [s].

        Returns:
            The alert, with ``polygons`` (footprint frame) and per-stage ``timings`` [s].
        """
        t0 = time.perf_counter()
        grid = self._grid
        grid.update(scans, base_pose, stamp)
        t1 = time.perf_counter()
        flat = grid.occupied_flat()
        labels = self._dbscan._fit(flat) if flat.size else np.empty(0, dtype=np.int64)
        self._labels = labels
        t2 = time.perf_counter()
        key = (grid.pose, grid.origin_index)
        prev = self._poly_in
        if (key == self._poly_key and prev is not None and np.array_equal(flat, prev[0])
                and np.array_equal(labels, prev[1])):
            hulls = self._poly_arr  # same cells, labels and pose as last time
            polygons = self._poly_out
        else:
            hulls = self._polygons(flat, labels)
            polygons = tuple(hulls.tolist())
            self._poly_key, self._poly_in, self._poly_out, self._poly_arr = key, (flat, labels), polygons, hulls
        t3 = time.perf_counter()
        alert = self.warner._update_geometries(hulls, stamp=float(stamp))
        t4 = time.perf_counter()
        timings = {"grid": t1 - t0, "clustering": t2 - t1, "polygons": t3 - t2,
                   "warning": t4 - t3, "total": t4 - t0}
        return _with_outputs(alert, polygons, timings)

    def update_from_polygons(self, polygons_footprint: Iterable[Any], stamp: float | None = None) -> Alert:
        """Algorithm 1 on obstacles given directly (bypassing the grid).

        Args:
            polygons_footprint: obstacles in the footprint (operator) frame: shapely
                geometries or (N, 2) vertex arrays [m].
            stamp: time [s] copied into the alert.
        """
        t0 = time.perf_counter()
        obstacles = list(polygons_footprint)
        alert = self.warner.update(obstacles, stamp=stamp)
        dt = time.perf_counter() - t0
        return dataclasses.replace(alert, polygons=tuple(obstacles), timings={"warning": dt, "total": dt})

    def _polygons(self, flat: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """Polygons (footprint frame) of the clusters, from occupied cells and labels, as
        an object array."""
        cfg = self.perception
        if flat.size == 0:
            return _NO_POLYGONS
        grid = self._grid
        pose = grid.pose
        assert pose is not None
        # T_footprint_odom as a complex affine map of grid-local cell centres:
        # p_footprint = rot * p_local + shift.
        bx, by, byaw = pose
        Tf = self.T_base_footprint
        yaw = byaw + Tf.yaw
        e_b = complex(math.cos(byaw), math.sin(byaw))
        origin_fp = complex(bx, by) + e_b * complex(Tf.x, Tf.y)  # footprint origin, odom
        rot = complex(math.cos(yaw), -math.sin(yaw))
        ox, oy = grid.origin
        shift = rot * (complex(ox, oy) - origin_fp)
        # Blocks of block x block cells sit on the odom lattice, so which cells share a
        # block depends on the window's origin modulo the block size.
        b = self._block
        ix, iy = grid.origin_index
        s = self._scratch
        n_pts, n_groups = _polygon_points(
            flat, labels, grid._centres, rot.real, rot.imag, shift.real, shift.imag, *self._box, self._range,
            b, ix % b, iy % b, KEEP_WHOLE, cfg.min_samples > 1, CMUL_FUSED, self._pts, self._groups,
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], self._best, self._touched)
        if n_groups == 0:
            return _NO_POLYGONS
        return grouped_hulls(self._pts[:n_pts], self._groups[:n_pts], cfg.concave_ratio, cfg.resolution)


_NO_POLYGONS = np.empty(0, dtype=object)


@njit
def _polygon_points(flat, labels, centres, rr, ri, sr, si, cx, cy, hx, hy, polygon_range, block, k0, k1,
                    keep_whole, drop_noise, fused, pts, groups, k_x, k_y, k_d, k_lab, k_flat, order, starts,
                    best, touched):  # pragma: no cover - compiled
    """The hull points of every cluster, grouped, for :func:`grouped_hulls`.

    Cells ``flat`` (M,) (row-major in an (n, n) grid, n = ``centres.shape[0]``, the cell
    centres along a row [m]) with cluster ``labels`` (M,) move to the footprint frame
    as ``(x + i y) (rr + i ri) + (sr + i si)``; noise (with ``drop_noise``) and cells
    farther than ``polygon_range`` [m] (< 0: no limit) from the box of centre (cx, cy)
    and half sides (hx, hy) are dropped. With ``block > 1``, a cluster of more than
    ``keep_whole`` cells keeps one cell per block of block x block cells (block row
    ``(row + k1) // block``, column ``(col + k0) // block``), the nearest to the box (the
    first on ties), in block order; a smaller cluster keeps every cell. A cluster of one
    point has it twice (a line string needs two).

    Writes ``pts[:P]`` (footprint frame [m]) and ``groups[:P]`` (0, 1, ... per cluster,
    in label order) and returns ``(P, G)``. ``k_*``, ``order`` (M,), ``starts`` (M + 2,)
    and ``touched`` (n_blocks,) are scratch; ``best`` (n_blocks,) is -1 on entry and exit.
    """
    m = flat.shape[0]
    n = centres.shape[0]
    inv_n = 1.0 / n
    k = 0
    n_labels = 0
    for i in range(m):
        lab = labels[i]
        if drop_noise and lab < 0:
            continue
        e = flat[i]
        row = int((e + 0.5) * inv_n)  # e // n (exact: the error is far below 0.5 / n)
        wx, wy = cmul(centres[e - row * n], centres[row], rr, ri, fused)
        wx += sr
        wy += si
        # distance to the footprint's bounding box (<= that to the footprint itself)
        qx = max(abs(wx - cx) - hx, 0.0)
        qy = max(abs(wy - cy) - hy, 0.0)
        if polygon_range >= 0.0 and (qx > polygon_range or qy > polygon_range):
            continue  # hypot(qx, qy) >= max(qx, qy): beyond the range
        # hypot(q, 0) = q exactly: the libm call only off the box's sides
        d = qy if qx == 0.0 else (qx if qy == 0.0 else math.hypot(qx, qy))
        if polygon_range >= 0.0 and not d <= polygon_range:
            continue
        k_x[k] = wx
        k_y[k] = wy
        k_d[k] = d
        k_lab[k] = lab
        k_flat[k] = e
        k += 1
        n_labels = max(n_labels, lab + 1)
    if k == 0:
        return 0, 0
    # counting sort by label (stable: cells stay in increasing flat order within a label)
    starts[:n_labels + 2] = 0
    for i in range(k):
        starts[k_lab[i] + 2] += 1
    for j in range(n_labels):
        starts[j + 2] += starts[j + 1]
    for i in range(k):
        j = k_lab[i] + 1
        order[starts[j]] = i
        starts[j] += 1
    # now cluster j's cells are order[starts[j]:starts[j + 1]]
    p = 0
    g = 0
    use_blocks = block > 1
    inv_b = 1.0 / block
    nb = (n + block - 1) // block + 1  # blocks per row
    for j in range(n_labels):
        lo = starts[j]
        hi = starts[j + 1]
        if hi == lo:
            continue
        p0 = p
        if use_blocks and hi - lo > keep_whole:
            nt = 0
            for t in range(lo, hi):
                i = order[t]
                e = k_flat[i]
                row = int((e + 0.5) * inv_n)
                # (row + k1) // block and (col + k0) // block, exact as for e // n
                blk = int((row + k1 + 0.5) * inv_b) * nb + int((e - row * n + k0 + 0.5) * inv_b)
                b = best[blk]
                if b < 0:
                    touched[nt] = blk
                    nt += 1
                    best[blk] = i
                elif k_d[i] < k_d[b]:
                    best[blk] = i
            touched[:nt].sort()
            for t in range(nt):
                blk = touched[t]
                i = best[blk]
                best[blk] = -1
                pts[p, 0] = k_x[i]
                pts[p, 1] = k_y[i]
                groups[p] = g
                p += 1
        else:
            for t in range(lo, hi):
                i = order[t]
                pts[p, 0] = k_x[i]
                pts[p, 1] = k_y[i]
                groups[p] = g
                p += 1
        if p - p0 == 1:
            pts[p, 0] = pts[p - 1, 0]  # one point: twice
            pts[p, 1] = pts[p - 1, 1]
            groups[p] = g
            p += 1
        g += 1
    return p, g
