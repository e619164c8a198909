"""The simulation's compiled kernels equal their plain-Python semantics (``py_func``)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from obstaware.sim.lidar import cast_beams, segment_columns
from obstaware.sim.operator import walk
from obstaware.sim.runner import finish_cycle
from obstaware.sim.world import advance_robot, limit_velocities, rectangle

def _same_but_hypot(x: np.ndarray, y: np.ndarray) -> None:
    """Equal up to the last bits of ``math.hypot``: compiled, it is the C library's
    ``hypot``, which differs from Python's by one ulp for about 0.5 % of inputs."""
    np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
    np.testing.assert_allclose(x, y, rtol=1e-15, atol=1e-300)


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    boxes = [rectangle(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3),
                       rng.uniform(0.1, 1.0), rng.uniform(0.1, 1.0)) for _ in range(3)]
    walls = np.array([[-4.0, -4.0, 4.0, -4.0], [4.0, -4.0, 4.0, 4.0], [4.0, 4.0, -4.0, 4.0],
                      [-4.0, 4.0, -4.0, -4.0], [1.0, 1.0, 1.0, 1.0]])   # the last: a point
    segs = np.vstack([walls] + [np.hstack([c, np.roll(c, -1, axis=0)]) for c in boxes])
    one = np.r_[np.zeros(len(walls), dtype=bool), np.ones(12, dtype=bool)]
    circles = np.column_stack((rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(0.02, 0.2, 2)))
    return segment_columns(segs), one, circles


@given(seed=st.integers(0, 10_000), noise=st.sampled_from([0.0, 0.02]),
       dropout=st.sampled_from([0.0, 0.1, 1.0]), rotate=st.booleans())
def test_cast_beams_compiled_equals_python(seed: int, noise: float, dropout: float, rotate: bool) -> None:
    rng = np.random.default_rng(seed)
    cols, one, circles = _scene(rng)
    n = 97
    a = np.r_[rng.uniform(-math.pi, math.pi, n - 4), 0.0, math.pi / 2, math.pi, -math.pi / 2]
    trig = np.empty((4, n))
    trig[0], trig[1] = np.cos(a), np.sin(a)
    trig[2], trig[3] = trig[0], trig[1]
    ox, oy, yaw = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)
    params = np.array([0.1, 3.5, noise, dropout])
    draws_n, draws_u = rng.standard_normal(n), rng.random(n)
    m = int(rng.integers(0, cols.shape[0] + 1))
    k = int(rng.integers(0, 3))
    outs = []
    for fn in (cast_beams, cast_beams.py_func):
        out, tr = np.empty(n), trig.copy()
        fn(ox, oy, math.cos(yaw), math.sin(yaw), rotate, tr, cols, one, m, circles, k, params,
           draws_n, draws_u, out)
        outs.append((out, tr))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    r = outs[0][0]
    assert np.all(np.isnan(r) | np.isposinf(r) | ((r >= 0.1) & (r <= 3.5)))
    if dropout == 1.0:
        assert np.all(np.isnan(r))


def test_cast_beams_without_objects_reads_no_return() -> None:
    n = 5
    trig = np.zeros((4, n))
    trig[0] = 1.0
    out = np.zeros(n)
    cast_beams(0.0, 0.0, 1.0, 0.0, True, trig, np.empty((0, 4)), np.empty(0, dtype=bool), 0,
               np.empty((0, 3)), 0, np.array([0.1, 40.0, 0.0, 0.0]), np.empty(0), np.empty(0), out)
    assert np.all(np.isposinf(out))


_v = st.floats(-20.0, 20.0)


@given(v=st.lists(_v, min_size=9, max_size=9), last=st.lists(_v, min_size=2, max_size=2),
       a_max=st.sampled_from([math.inf, 0.6, 5.0]), bad=st.sampled_from([None, 0, 4, 8]))
def test_robot_kernels_compiled_equal_python(v: list[float], last: list[float], a_max: float,
                                              bad: int | None) -> None:
    if bad is not None:
        v[bad] = math.nan
    limits = np.array([1 / 3.0] + [1 / math.radians(w) for w in (120, 120, 180, 180, 180, 180)]
                      + [1.5, a_max, 0.002])
    va = np.array(v)
    got = []
    for lim, adv in ((limit_velocities, advance_robot), (limit_velocities.py_func, advance_robot.py_func)):
        out = np.full(9, 7.0)
        status = lim(va, last[0], last[1], limits, out)
        q, qd, state = np.arange(9.0), np.array(last + [0.0] * 7), np.zeros(7)
        status2 = adv(q, qd, state, limits, va)
        got.append((status, out, status2, q, qd, state))
    (s1, o1, t1, q1, d1, e1), (s2, o2, t2, q2, d2, e2) = got
    assert s1 == s2 and t1 == t2
    for x, y in ((o1, o2), (q1, q2), (d1, d2), (e1, e2)):
        _same_but_hypot(x, y)
    if bad is not None:
        assert s1 == -1 and t1 == -1 and np.all(o1 == 7.0) and np.array_equal(q1, np.arange(9.0))
    else:
        assert math.hypot(o1[0] - last[0], o1[1] - last[1]) <= a_max * 0.002 * (1 + 1e-12) or s1 == 1
        assert math.hypot(o1[0], o1[1]) <= 1.5 * (1 + 1e-12) or a_max < math.inf


@given(state=st.lists(st.floats(-3.0, 3.0), min_size=8, max_size=8),
       f=st.lists(st.floats(-400.0, 400.0), min_size=2, max_size=2))
def test_walk_compiled_equals_python(state: list[float], f: list[float]) -> None:
    params = np.array([1.2, 60.0, 0.65])
    a, b = np.array(state), np.array(state)
    walk(a, params, 0.002, f[0], f[1])
    walk.py_func(b, params, 0.002, f[0], f[1])
    _same_but_hypot(a, b)


@given(seed=st.integers(0, 10_000), k=st.integers(0, 3))
def test_finish_cycle_compiled_equals_python(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    q, qd, rs, os_ = rng.normal(size=9), rng.normal(size=9), rng.normal(size=7), rng.normal(size=8)
    wp = np.array([1.2, 60.0, 0.65])
    consts = np.array([3000.0, 100.0, *rng.normal(size=3), 0.2, 0.76, 0.002, 500.0])
    io = rng.normal(size=6)
    x, y, z, alpha = rng.normal(size=4).tolist()
    v_d = rng.normal(size=3)
    results = []
    for fn in (finish_cycle, finish_cycle.py_func):
        arrs = [a.copy() for a in (q, qd, rs, os_, io)]
        log = np.zeros((4, 19))
        fn(arrs[0], arrs[1], arrs[2], arrs[3], wp, consts, arrs[4], log, k, x, y, z, alpha, v_d)
        results.append((arrs, log))
    for a, b in zip(results[0][0], results[1][0]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[0][1][k, 13] == alpha and results[0][1][k, 5] == x
