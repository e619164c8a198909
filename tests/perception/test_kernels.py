"""The perception pipeline's compiled kernels equal their plain-Python semantics
(``kernel.py_func``) and simple numpy references of what they replace."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from obstaware import (
    DataError,
    Footprint,
    LaserMount,
    ObstacleWarningModule,
    PerceptionConfig,
    RollingGrid,
    Scan,
)
from obstaware._jit import njit
from obstaware.perception import grid as grid_mod
from obstaware.perception import module as module_mod
from obstaware.perception._numeric import CABS_MODE, CMUL_FUSED, cabs, cmul, fma
from obstaware.perception.clustering import GridDBSCAN, _grid_dbscan
from obstaware.perception.polygons import KEEP_WHOLE
from obstaware.warning.warner import ObstacleWarner, _min_distances

from .scenes import box, scans_at

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


# -- rounding helpers -------------------------------------------------------------------------

@njit
def _compiled_fma(x, y, z):
    return fma(x, y, z)


@given(finite, finite, finite)
def test_fma_rounds_once_in_python_and_compiled_code(a, b, c) -> None:
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    want = float(exact) if exact != 0 else a * b + c
    assert fma(a, b, c) == want
    assert _compiled_fma(a, b, c) == want


def test_fma_of_non_finite_values_is_the_unfused_formula() -> None:
    assert math.isnan(fma(math.nan, 1.0, 2.0))
    assert fma(math.inf, 2.0, 1.0) == math.inf
    assert fma(2.0, 3.0, -math.inf) == -math.inf


def test_cmul_and_cabs_round_like_numpy_on_this_machine() -> None:
    rng = np.random.default_rng(5)
    z = rng.normal(size=4000) * 30 + 1j * rng.normal(size=4000) * 30
    z[:6] = (0.0, 1.0, 1j, -2.5 + 0.0j, 1e-300 + 1e-300j, 3e200 - 4e200j)
    k = complex(math.cos(0.7), math.sin(0.7)) / 0.05
    want = z * k
    want_abs = np.abs(z)
    for mul, mag in ((cmul, cabs), (cmul.py_func, cabs.py_func)):
        got = np.array([complex(*mul(v.real, v.imag, k.real, k.imag, CMUL_FUSED)) for v in z[:500]])
        np.testing.assert_array_equal(got, want[:500])
        np.testing.assert_array_equal([mag(v.real, v.imag, CABS_MODE) for v in z[:500]], want_abs[:500])
    got = np.array([complex(*cmul(v.real, v.imag, k.real, k.imag, CMUL_FUSED)) for v in z])
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal([cabs(v.real, v.imag, CABS_MODE) for v in z], want_abs)


def test_cabs_of_special_values() -> None:
    for mode in (0, 1, 2):
        assert cabs(math.inf, math.nan, mode) == math.inf
        assert math.isnan(cabs(math.nan, 1.0, mode))
        assert cabs(0.0, 0.0, mode) == 0.0
        assert cabs(-3.0, 4.0, mode) == 5.0


@given(st.floats(-60.0, 60.0, allow_nan=False))
def test_mod_two_pi_is_pythons_float_modulo(a) -> None:
    want = a % (2 * math.pi)
    assert grid_mod._mod_two_pi(a) == want
    assert grid_mod._mod_two_pi.py_func(a) == want
    for edge in (-2 * math.pi, 0.0, -0.0, 2 * math.pi, 4 * math.pi, -1e-300, np.nextafter(2 * math.pi, 0)):
        assert grid_mod._mod_two_pi(edge) == edge % (2 * math.pi)


# -- rolling grid -----------------------------------------------------------------------------

@settings(max_examples=12)
@given(st.integers(0, 2**31), st.sampled_from([1, 2, 3]), st.sampled_from([0.3, 2.0, math.inf]),
       st.sampled_from([0.0, 0.05]), st.booleans(), st.booleans())
def test_grid_kernels_equal_their_python_semantics(seed, min_hits, decay, margin, reverse, with_fp) -> None:
    cfg = PerceptionConfig(grid_size=3.0, min_hits=min_hits, decay_time=decay, footprint_margin=margin,
                           clearing_margin=0.05, raytrace_range=2.5, obstacle_range=2.2)
    footprint = [(-0.4, -0.3), (1.2, -0.3), (1.2, 0.3), (-0.4, 0.3)] if with_fp else None
    compiled, python = RollingGrid(cfg, footprint), RollingGrid(cfg, footprint)
    rng = np.random.default_rng(seed)
    walls = np.r_[box(0.2, 0.1, 3.2, 2.6), box(0.9, -0.7, 0.3, 0.3)]
    mp = pytest.MonkeyPatch()
    try:
        for i in range(12):
            t = 0.1 * i + (0.0 if i != 7 else -0.15)  # one stamp a little out of order
            pose = (0.05 * i * rng.random(), -0.04 * i, 0.2 * i + rng.normal(0, 0.05))
            person = [(-0.6 + 0.06 * i, 0.6, 0.12)]
            pairs = scans_at(pose, walls, person, n_beams=150, noise=0.01, rng=rng, stamp=t)
            sc, m = pairs[0]
            r = sc.ranges.copy()
            r[rng.integers(0, r.size, 8)] = np.nan
            r[rng.integers(0, r.size, 4)] = np.inf
            r[rng.integers(0, r.size, 4)] = 99.0
            r[rng.integers(0, r.size, 4)] = 0.001
            if reverse:
                sc = Scan(r[::-1].copy(), sc.angle_min + sc.angle_increment * (len(r) - 1),
                          -sc.angle_increment, sc.range_min, 8.0, stamp=t)
            else:
                sc = Scan(r, sc.angle_min, sc.angle_increment, sc.range_min, sc.range_max, stamp=t)
            pairs[0] = (sc, m)
            if i % 5 == 4:
                pairs = pairs[:1]
            if i == 9:
                pairs = []  # an update without scans: decay and the footprint only
            compiled.update(pairs, pose, t)
            mp.setattr(grid_mod, "_grid_step", grid_mod._grid_step.py_func)
            mp.setattr(grid_mod, "_roll_cells", grid_mod._roll_cells.py_func)
            python.update(pairs, pose, t)
            mp.undo()
            assert compiled.origin_index == python.origin_index
            np.testing.assert_array_equal(compiled.hits, python.hits)
            np.testing.assert_array_equal(compiled.last_hit, python.last_hit)
            np.testing.assert_array_equal(compiled.occupied_flat(), python.occupied_flat())
            # cells outside the evidence list hold nothing (what the sparse roll relies on)
            np.testing.assert_array_equal(np.flatnonzero(compiled.hits.reshape(-1)),
                                          np.sort(compiled._evidence))
    finally:
        mp.undo()


def test_a_saturated_count_stays_saturated_at_255() -> None:
    grid = RollingGrid(PerceptionConfig(grid_size=0.4, resolution=0.05, min_hits=255, obstacle_range=1.0))
    inc = 2 * math.pi / 8
    r = np.full(8, np.nan)
    r[4] = 0.1  # a hit 0.1 m ahead of the laser at the grid's centre
    for i in range(300):
        grid.update([(Scan(r, -math.pi, inc, 0.05, 2.0), LaserMount())], (0.0, 0.0, 0.0), 0.1 * i)
        assert grid.occupied_flat().size == (1 if i >= 254 else 0)
    assert int(grid.hits.max()) == 255


def test_rolling_far_clears_and_rolling_back_keeps_nothing_stale() -> None:
    cfg = PerceptionConfig(grid_size=2.0, min_hits=1, decay_time=100.0)
    grid = RollingGrid(cfg)
    walls = box(0.0, 0.0, 1.6, 1.6)
    grid.update(scans_at((0.0, 0.0, 0.0), walls, [], n_beams=360), (0.0, 0.0, 0.0), 0.0)
    assert grid.occupied_flat().size > 50
    grid.update([], (5.0, 0.0, 0.0), 0.1)          # farther than the window: all gone
    assert grid.occupied_flat().size == 0 and not grid.hits.any() and np.isneginf(grid.last_hit).all()
    grid.update([], (0.0, 0.0, 0.0), 0.2)
    assert grid.occupied_flat().size == 0 and not grid.hits.any()


# -- clustering -------------------------------------------------------------------------------

@settings(max_examples=60)
@given(st.integers(2, 25), st.integers(2, 25), st.sampled_from([0.05, 0.2, 0.5]),
       st.sampled_from([1.2, 1.5, 2.4, 3.1]), st.integers(1, 6), st.integers(0, 2**31))
def test_grid_dbscan_kernel_equals_its_python_semantics(rows, cols, density, eps_cells, min_samples, seed) -> None:
    mask = np.random.default_rng(seed).random((rows, cols)) < density
    flat = np.flatnonzero(mask)
    g = GridDBSCAN(mask.shape, eps_cells, min_samples)
    if flat.size == 0:
        return
    want = np.empty(flat.size, dtype=np.int64)
    n = _grid_dbscan.py_func(flat, g._padded_of, g._img, g._offsets, g.shape[1], g._widths, g.min_samples,
                             g._parent, g._core, g._rows_of, g._cols_of, g._ptr, want)
    assert np.all(g._img == -1)
    np.testing.assert_array_equal(g.fit(flat), want)
    assert n == want.max() + 1
    assert np.all(g._img == -1)


# -- polygon points ---------------------------------------------------------------------------

def _reference_points(module, flat, labels):
    """The pre-kernel numpy implementation of the polygon points (odom cells -> footprint
    frame, polygon_range, one cell per block nearest the box), as (points, labels)."""
    cfg = module.perception
    if cfg.min_samples > 1:
        keep = labels >= 0
        flat, labels = flat[keep], labels[keep]
    grid = module.grid
    bx, by, byaw = grid.pose
    Tf = module.T_base_footprint
    yaw = byaw + Tf.yaw
    origin_fp = complex(bx, by) + complex(math.cos(byaw), math.sin(byaw)) * complex(Tf.x, Tf.y)
    rot = complex(math.cos(yaw), -math.sin(yaw))
    ox, oy = grid.origin
    shift = rot * (complex(ox, oy) - origin_fp)
    n = grid.shape[0]
    rows, cols = np.divmod(flat, n)
    w = (grid._centres[cols] + 1j * grid._centres[rows]) * rot + shift
    cx, cy, hx, hy = module._box
    q = np.abs((w - complex(cx, cy)).view(np.float64).reshape(-1, 2)) - (hx, hy)
    np.maximum(q, 0.0, out=q)
    d = np.hypot(q[:, 0], q[:, 1])
    if cfg.polygon_range is not None:
        near = d <= cfg.polygon_range
        flat, labels, w, d = flat[near], labels[near], w[near], d[near]
    if flat.size == 0:
        return np.empty((0, 2)), np.empty(0, dtype=np.int64)
    if module._block > 1:
        b = module._block
        ix, iy = grid.origin_index
        nb = -(-n // b) + 1
        r_all, c_all = np.divmod(np.arange(n * n), n)
        block = (((r_all + iy % b) // b) * nb + (c_all + ix % b) // b)[flat]
        small = np.bincount(labels)[labels] <= KEEP_WHOLE
        block = np.where(small, module._n_blocks + flat, block)
        key = labels * (module._n_blocks + grid.shape[0] ** 2) + block
        order = np.lexsort((d, key))
        key = key[order]
        first = order[np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1])))]
        labels, w = labels[first], w[first]
    else:
        order = np.argsort(labels, kind="stable")
        labels, w = labels[order], w[order]
    return w.view(np.float64).reshape(-1, 2), labels


@settings(max_examples=25)
@given(st.integers(0, 2**31), st.sampled_from([0.0, 0.1, 0.15]), st.sampled_from([None, 1.1, 1.6]),
       st.sampled_from([1, 3]))
def test_polygon_points_kernel_equals_numpy_reference_and_python(seed, spacing, polygon_range, min_samples) -> None:
    rng = np.random.default_rng(seed)
    cfg = PerceptionConfig(grid_size=4.0, hull_point_spacing=spacing, polygon_range=polygon_range,
                           min_samples=min_samples, min_hits=1)
    module = ObstacleWarningModule(Footprint.paper_default(), perception=cfg)
    pose = (rng.normal(0, 0.3), rng.normal(0, 0.3), rng.uniform(-math.pi, math.pi))
    walls = np.r_[box(0.3, 0.0, 3.6, 3.4), box(rng.uniform(-1, 1), rng.uniform(0.6, 1.2), 0.4, 0.3)]
    people = [(rng.uniform(-1.5, -0.6), rng.uniform(-1, 1), 0.15), (0.9, -1.1, 0.03)]
    module.update(scans_at(pose, walls, people, n_beams=500, noise=0.01, rng=rng), pose, 0.0)
    flat = module.grid.occupied_flat()
    labels = module.cluster_labels
    assert flat.size
    want_pts, want_lab = _reference_points(module, flat, labels)
    for kernel in (module_mod._polygon_points, module_mod._polygon_points.py_func):
        pts = np.full_like(module._pts, np.nan)
        groups = np.full_like(module._groups, -1)
        s = module._scratch
        b = module._block
        ix, iy = module.grid.origin_index
        n_pts, n_groups = kernel(
            flat, labels, module.grid._centres, *_affine(module), *module._box, module._range, b, ix % b,
            iy % b, KEEP_WHOLE, cfg.min_samples > 1, CMUL_FUSED, pts, groups, *s, module._best, module._touched)
        assert np.all(module._best == -1)
        # lone points come twice (a line string needs two); otherwise the reference's points
        g = groups[:n_pts]
        counts = np.bincount(np.unique(want_lab, return_inverse=True)[1]) if want_lab.size else np.empty(0, int)
        rep = np.repeat(np.where(counts == 1, 2, 1), counts)
        np.testing.assert_array_equal(pts[:n_pts], np.repeat(want_pts, rep, axis=0))
        np.testing.assert_array_equal(g, np.repeat(np.unique(want_lab, return_inverse=True)[1], rep))
        assert n_groups == counts.size


def _affine(module):
    bx, by, byaw = module.grid.pose
    Tf = module.T_base_footprint
    yaw = byaw + Tf.yaw
    origin_fp = complex(bx, by) + complex(math.cos(byaw), math.sin(byaw)) * complex(Tf.x, Tf.y)
    rot = complex(math.cos(yaw), -math.sin(yaw))
    ox, oy = module.grid.origin
    shift = rot * (complex(ox, oy) - origin_fp)
    return rot.real, rot.imag, shift.real, shift.imag


# -- warner distances -------------------------------------------------------------------------

def _reference_distances(allv, owner, s, n):
    """The pre-kernel numpy implementation of the paper's distances."""
    dx = allv[:, 0][None, :] - s[:, 0][:, None]
    dy = allv[:, 1][None, :] - s[:, 1][:, None]
    dx *= dx
    dy *= dy
    dx += dy
    d2v = dx.min(axis=0)
    counts = np.bincount(owner, minlength=n)
    starts = np.zeros(n, dtype=np.intp)
    np.cumsum(counts[:-1], out=starts[1:])
    mins = np.minimum.reduceat(d2v, starts)
    hits = np.flatnonzero(d2v == np.repeat(mins, counts))
    first = hits[np.searchsorted(hits, starts)]
    best_s = np.argmin(dx[:, first], axis=0)
    return np.sqrt(mins), s[best_s], allv[first]


@settings(max_examples=60)
@given(st.lists(st.integers(1, 9), min_size=1, max_size=8), st.integers(0, 2**31), st.booleans())
def test_min_distances_kernel_equals_numpy_reference(sizes, seed, lattice) -> None:
    rng = np.random.default_rng(seed)
    n = len(sizes)
    owner = np.repeat(np.arange(n), sizes)
    allv = rng.normal(0, 1.5, (owner.size, 2))
    if lattice:  # ties: equal distances to several sample points and vertices
        allv = np.round(allv * 4) / 4
    s = Footprint.paper_default().sample_points
    want = _reference_distances(allv, owner, s, n)
    for kernel in (_min_distances, _min_distances.py_func):
        d, p_fp, p_obs = np.empty(n), np.empty((n, 2)), np.empty((n, 2))
        assert kernel(allv, owner, s, d, p_fp, p_obs) == 0
        np.testing.assert_array_equal(d, want[0])
        np.testing.assert_array_equal(p_fp, want[1])
        np.testing.assert_array_equal(p_obs, want[2])


def test_min_distances_reports_empty_obstacles_and_non_finite_vertices() -> None:
    s = Footprint.paper_default().sample_points
    out = (np.empty(2), np.empty((2, 2)), np.empty((2, 2)))
    assert _min_distances(np.zeros((2, 2)), np.array([0, 0]), s, *out) == 1   # obstacle 1 empty
    assert _min_distances(np.zeros((2, 2)), np.array([0, 2]), s, *out) == 1
    assert _min_distances(np.array([[0.0, 1.0], [np.nan, 0.0]]), np.array([0, 1]), s, *out) == 2


def test_warner_fast_path_raises_the_same_errors_as_update() -> None:
    warner = ObstacleWarner()
    geoms = np.array([shapely.Point(3, 0), shapely.Polygon()], dtype=object)
    with pytest.raises(DataError, match="obstacle 1 is an empty geometry"):
        warner._update_geometries(geoms)
    geoms = np.array([shapely.Point(3, 0), shapely.Point(np.nan, 0)], dtype=object)
    with pytest.raises(DataError, match="obstacle 1 has non-finite"):
        warner._update_geometries(geoms)
    a = warner._update_geometries(np.array([shapely.Point(0.0, 1.0)], dtype=object), stamp=2.0)
    b = ObstacleWarner().update([shapely.Point(0.0, 1.0)], stamp=2.0)
    assert (a.region, a.distance, a.closest_index, a.stamp) == (b.region, b.distance, b.closest_index, b.stamp)


def test_two_modules_fed_the_same_cycles_agree() -> None:
    """Two modules fed the same cycles give identical alerts and polygons (the kernels
    keep no state outside the objects)."""
    rng = np.random.default_rng(2)
    walls = np.r_[box(0.5, 0.0, 5.0, 4.0), box(2.3, 0.4, 0.4, 0.4), box(-1.0, 1.2, 0.3, 0.5)]
    m1, m2 = ObstacleWarningModule(Footprint.paper_default()), ObstacleWarningModule(Footprint.paper_default())
    for i in range(8):
        pose = (0.03 * i, 0.01 * i, 0.05 * i)
        pairs = scans_at(pose, walls, [], n_beams=700, noise=0.01, rng=rng, stamp=0.04 * i)
        a1, a2 = m1.update(pairs, pose, 0.04 * i), m2.update(pairs, pose, 0.04 * i)
        assert [p.wkb for p in a1.polygons] == [p.wkb for p in a2.polygons]
        assert (a1.region, a1.distance) == (a2.region, a2.distance)


# -- hull input ---------------------------------------------------------------------------------

@settings(max_examples=40)
@given(st.lists(st.integers(2, 12), min_size=1, max_size=6), st.integers(0, 2**31))
def test_wkb_line_strings_are_shapelys_line_strings_bit_for_bit(sizes, seed) -> None:
    from obstaware.perception.polygons import _wkb_linestrings

    rng = np.random.default_rng(seed)
    group = np.repeat(np.arange(len(sizes), dtype=np.intp), sizes)
    points = rng.normal(0, 3, (group.size, 2))
    points[0] = (-0.0, 1e-300)
    points[-1] = (1e300, -5e-324)
    want = shapely.to_wkb(shapely.linestrings(points, indices=group), byte_order=1)
    for kernel in (_wkb_linestrings, _wkb_linestrings.py_func):
        buf = np.zeros(9 * len(sizes) + 16 * group.size, dtype=np.uint8)
        ends = np.empty(len(sizes), dtype=np.int64)
        kernel(points.view(np.uint64), group, buf, ends)
        data = buf.tobytes()
        got = [data[a:b] for a, b in zip([0, *ends.tolist()], ends.tolist())]
        assert got == list(want)
        assert ends[-1] == buf.size
