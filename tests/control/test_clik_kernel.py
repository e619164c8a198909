"""The compiled CLIK kernel: equal to its own Python semantics and to independent math."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from obstaware import _jit
from obstaware.control import UR16E_Q_DEF, KairosKinematics, WholeBodyCLIK
from obstaware.control import clik_kernel as kernel

KIN = KairosKinematics()
Q_DEF = np.array([0.0, 0.0, 0.0, *UR16E_Q_DEF])


def random_rotation(rng: np.random.Generator, angle: float | None = None) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    theta = rng.uniform(0.0, math.pi) if angle is None else angle
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K


@pytest.mark.skipif(_jit._disabled, reason="OBSTAWARE_JIT=0 runs the kernels as Python")
def test_kernels_are_compiled_unless_disabled() -> None:
    # with numba installed (a core dependency) and OBSTAWARE_JIT unset, the kernels are
    # machine code; the speed targets depend on it
    assert _jit.ENABLED
    assert kernel.clik_step is not kernel.clik_step.py_func


def test_fk_jacobian_kernel_matches_the_kinematics_model() -> None:
    rng = np.random.default_rng(11)
    pose, J = np.empty(12), np.empty((6, 9))
    for _ in range(50):
        q = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-6, 6, 6)])
        kernel.fk_jacobian(KIN._kernel_links, KIN._kernel_frames, q, pose, J)
        T, J_ref = KIN.fk_jacobian(q)
        np.testing.assert_allclose(pose[:3], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(pose[3:].reshape(3, 3), T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(J, J_ref, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, math.pi))
def test_log_rotation_inverts_the_exponential(seed: int, angle: float) -> None:
    rng = np.random.default_rng(seed)
    R = random_rotation(rng, angle)
    w = np.empty(3)
    kernel.log_rotation(*R.reshape(-1).tolist(), w)
    assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-6)
    # exp(w) gives R back (the axis sign is ambiguous only at exactly pi)
    theta = np.linalg.norm(w)
    if theta > 1e-12:
        a = w / theta
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        R2 = np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K
        np.testing.assert_allclose(R2, R, atol=1e-6)


def test_cholesky_solve_solves_and_refuses_indefinite() -> None:
    rng = np.random.default_rng(3)
    L = np.empty((6, 6))
    for _ in range(20):
        M = rng.normal(size=(6, 6))
        A = M @ M.T + 0.1 * np.eye(6)
        b = rng.normal(size=6)
        x = b.copy()
        assert kernel._cholesky_solve(A, x, L, 0.0)
        np.testing.assert_allclose(A @ x, b, atol=1e-9)
        x = b.copy()
        assert kernel._cholesky_solve(A, x, L, 1.0)  # the shifted system
        np.testing.assert_allclose((A + np.eye(6)) @ x, b, atol=1e-9)
    b = np.ones(6)
    assert not kernel._cholesky_solve(-np.eye(6), b, L, 0.0)
    np.testing.assert_array_equal(b, 1.0)  # unchanged when it cannot factorise
    assert not kernel._cholesky_solve(np.full((6, 6), math.nan), b, L, 0.0)


def test_compiled_step_equals_its_python_semantics() -> None:
    """The machine code computes what the Python source says, bound by bound."""
    clik = WholeBodyCLIK(KIN)
    rng = np.random.default_rng(5)
    for i in range(60):
        q = Q_DEF + rng.normal(0.0, 0.3 if i % 2 else 0.02, 9)
        T = KIN.fk(q)
        T[:3, 3] += rng.normal(0.0, 0.05, 3)
        values = [
            *q,
            *T[:3, 3],
            *T[:3, :3].reshape(-1),
            *rng.normal(0.0, 0.5, 6),
            (0.002, 0.05)[i % 2],
            (math.inf, 0.01)[i % 3 == 0],
            float(i % 5 == 0),
            1.0,
        ]
        results = []
        for fn in (kernel.clik_step, kernel.clik_step.py_func):
            inp = np.array(values)
            out = np.zeros(9 + 21)
            lower, upper = clik._bl.copy(), clik._bu.copy()
            H, f = np.zeros((9, 9)), np.zeros(9)
            code = fn(
                clik._links,
                clik._frames,
                clik._joint,
                clik._task,
                clik._poly,
                clik._scal,
                inp,
                out,
                lower,
                upper,
                H,
                f,
            )
            results.append((code, out, lower, upper, H, f))
        (c1, *a), (c2, *b) = results
        assert c1 == c2
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)


def test_leash_and_anchor() -> None:
    clik = WholeBodyCLIK(KIN)
    q = Q_DEF.copy()
    T = KIN.fk(q)
    far = T[:3, 3] + [1.0, 0.0, 0.0]
    base = [*q, *far, *T[:3, :3].reshape(-1), 0, 0, 0, 0, 0, 0, 0.002]
    clik._solve([*base, 0.05, 0.0])  # leash 5 cm
    p_d = clik._out[9 + 18 : 9 + 21]
    np.testing.assert_allclose(p_d, T[:3, 3] + [0.05, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(clik.last_error[:3], [0.05, 0.0, 0.0], atol=1e-12)
    clik._solve([*base, 0.05, 1.0])  # anchor: the reference is the measured pose
    np.testing.assert_allclose(clik._out[9 + 18 : 9 + 21], T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(clik.last_error, 0.0, atol=1e-12)
