r"""Whole-body closed-loop inverse kinematics as one bounded QP per control step.

Paper Eq. 1. The primary task

.. math:: L_1 = \|\dot x_d + K(x_d - x) - J\dot q\|^2_{W_1} + \|k\dot q\|^2_{W_2}

has the damped weighted least-squares solution
:math:`\dot q_1 = (J^T W_1 J + k^2 W_2)^{-1} J^T W_1 e`, :math:`e = \dot x_d + K(x_d - x)`.
The secondary task :math:`L_2 = \|q_{def} - q\|^2_{W_3}` contributes its negative gradient
:math:`\dot q_0 = 2 W_3 (q_{def} - q)` projected onto the null space of :math:`J`,
:math:`N\dot q_0` with :math:`N = I - J^\#J` and the :math:`W_2`-weighted
pseudo-inverse :math:`J^\# = W_2^{-1}J^T(JW_2^{-1}J^T)^{-1}`, so :math:`JN = 0`:
it cannot change the end-effector twist.

Both are combined into a single QP whose unconstrained minimiser is exactly the paper's
:math:`\dot q_1 + N\dot q_0`:

.. math:: \min_{\dot q}\ \|e - J\dot q\|^2_{W_1} + k^2\|\dot q - N\dot q_0\|^2_{W_2}
          \quad\text{s.t.}\quad \underline{\dot q} \le \dot q \le \overline{\dot q},\
          |n_j^T (\dot x_b, \dot y_b)| \le v_b \cos(\pi/m)

(expand it: the gradient at :math:`\dot q_1 + N\dot q_0` vanishes because
:math:`JN\dot q_0 = 0`). The secondary task is therefore *inside* the QP, and the result
honours every bound. The bounds are the joint speed limits, the joint position limits
turned into speed bounds that stop at the limit
(:math:`\overline{\dot q} = \min(\dot q_{max}, g\,(q_{max} - q)/\Delta t)`, never below 0,
and symmetrically below), the base yaw-rate limit and the base speed disc replaced by an
inscribed regular polygon with :math:`m` sides (rows :math:`n_j`).

The pose error :math:`x_d - x` is ``[p_d - p; log(R_d R^T)]``: the rotation error is the
rotation vector (log map) of the world-frame rotation that takes the current orientation
to the desired one, not a difference of Euler angles.

Solvers: daqp through its own ``Model`` interface (workspace allocated once, warm-started
from the previous active set) or quadprog; never a generic wrapper in the loop.

Everything but the solver runs in one compiled kernel per step
(:mod:`obstaware.control.kernels`): FK, Jacobian, pose error, bounds, null-space
projection and the unconstrained minimiser. When that minimiser is within every bound the
solver sees, it is the QP's solution and the solver is skipped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from obstaware.control import kernels as _kernel
from obstaware.control.config import CLIKConfig
from obstaware.control.kinematics import KairosKinematics, check_pose
from obstaware.errors import ConfigurationError, DataError, MissingDependencyError, ObstawareError

__all__ = ["QPSolverError", "WholeBodyCLIK", "pose_error", "rotation_log"]

_REGULARISATION = 1e-9  # added to the diagonal of J W2^-1 J^T if it does not factorise
_MARGIN = 1e-5  # [rad/s, m/s]: bounds handed to the solver are this much tighter
_ACTIVE_TOLERANCE = 1e-8  # [rad/s, m/s]: a solver result this close to a bound has it active


class QPSolverError(ObstawareError, RuntimeError):
    """The QP solver did not return an optimal solution (the message has its exit flag)."""


def rotation_log(R: npt.ArrayLike) -> np.ndarray:
    """Rotation vector (axis times angle, angle in [0, pi]) of a rotation matrix (3, 3) [rad]."""
    r = np.asarray(R, dtype=float).reshape(-1).tolist()
    if len(r) != 9:
        raise DataError(f"R must be a 3 x 3 rotation matrix, got {len(r)} entries")
    w = np.empty(3)
    _kernel.log_rotation(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], w)
    return w


def pose_error(T_world_ee: npt.ArrayLike, T_world_d: npt.ArrayLike) -> np.ndarray:
    """``x_d - x`` as ``[p_d - p; log(R_d R^T)]`` in the world frame [m, rad], shape (6,)."""
    T = check_pose(T_world_ee, "T_world_ee")
    Td = check_pose(T_world_d, "T_world_d")
    return np.concatenate([Td[:3, 3] - T[:3, 3], rotation_log(Td[:3, :3] @ T[:3, :3].T)])


def _tightened(lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounds the solver sees: ``_MARGIN`` inside, or the middle of a narrower band."""
    wide = ub - lb > 2.0 * _MARGIN
    mid = 0.5 * (lb + ub)
    return np.where(wide, lb + _MARGIN, mid), np.where(wide, ub - _MARGIN, mid)


class _DaqpBackend:
    """daqp's Model: workspace set up once, data updated in place each step."""

    def __init__(
        self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> None:
        import daqp  # the qp extra

        self.name = "daqp"
        self._model = daqp.Model()
        sense = np.zeros(bu.shape[0], dtype=np.int32)
        flag = self._model.setup(H, f, A, bu, bl, sense)
        flag = flag[0] if isinstance(flag, tuple) else flag
        if flag < 0:
            raise QPSolverError(f"daqp setup failed (exit flag {flag})")
        self.iterations = 0

    def solve(
        self, H: np.ndarray, f: np.ndarray, bu: np.ndarray, bl: np.ndarray, bounds_changed: bool
    ) -> np.ndarray:
        if bounds_changed:
            self._model.update(H=H, f=f, bupper=bu, blower=bl)
        else:
            self._model.update(H=H, f=f)
        x, _, flag, info = self._model.solve()
        if flag < 1:
            raise QPSolverError(f"daqp returned exit flag {flag} (1 = optimal)")
        self.iterations = info["iterations"]
        return x  # type: ignore[no-any-return]


class _QuadprogBackend:
    """quadprog's dense Goldfarb-Idnani solver (no warm start)."""

    def __init__(self, n: int, A: np.ndarray) -> None:
        import quadprog  # the qp extra

        self.name = "quadprog"
        self._solve_qp = quadprog.solve_qp
        eye = np.eye(n)
        self._C = np.ascontiguousarray(np.hstack([eye, -eye, A.T, -A.T]))
        self._b = np.zeros(self._C.shape[1])
        self._n = n
        self.iterations = 0

    def solve(
        self, H: np.ndarray, f: np.ndarray, bu: np.ndarray, bl: np.ndarray, bounds_changed: bool
    ) -> np.ndarray:
        n, m = self._n, bu.shape[0] - self._n
        b = self._b
        b[:n] = bl[:n]
        b[n : 2 * n] = -bu[:n]
        b[2 * n : 2 * n + m] = bl[n:]
        b[2 * n + m :] = -bu[n:]
        try:
            x, _, _, iters, _, _ = self._solve_qp(H, -f, self._C, b, 0)
        except ValueError as err:
            raise QPSolverError(f"quadprog failed: {err}") from err
        self.iterations = int(iters[0])
        return x  # type: ignore[no-any-return]


class WholeBodyCLIK:
    """Paper Eq. 1 as a bounded QP: joint and base velocities from a desired pose and twist.

    Args:
        kinematics: The robot model; default :class:`KairosKinematics` (the paper's Kairos).
        config: :class:`~obstaware.control.config.CLIKConfig`; default: the paper's values.
        **overrides: Fields of the config to change, e.g. ``WholeBodyCLIK(solver="quadprog")``.

    Raises:
        ConfigurationError: weights or q_def do not match the robot's joint count.
        MissingDependencyError: the requested QP solver is not installed
            (``pip install obstaware[qp]``).
    """

    def __init__(
        self,
        kinematics: KairosKinematics | None = None,
        config: CLIKConfig | None = None,
        **overrides: Any,
    ) -> None:
        if overrides:
            base = config.model_dump() if config is not None else {}
            config = CLIKConfig(**{**base, **overrides})
        self.config = cfg = config if config is not None else CLIKConfig()
        self.kinematics = kin = kinematics if kinematics is not None else KairosKinematics()
        n = kin.n
        if len(cfg.w2) != n or len(cfg.q_def) != kin.n_arm:
            raise ConfigurationError(
                f"CLIKConfig is for {len(cfg.q_def)} arm joints (w2 has {len(cfg.w2)} entries) "
                f"but the robot has {kin.n_arm} arm joints ({n} coordinates): give w2, w3 "
                f"with {n} entries and q_def with {kin.n_arm}"
            )
        if any(cfg.w3[:3]):
            raise ConfigurationError(
                f"CLIKConfig.w3 base entries (={cfg.w3[:3]}) must be 0: q_def covers the arm only"
            )
        self.n = n
        k = cfg.damping
        w2 = np.array(cfg.w2, dtype=float)
        w3x2 = 2.0 * cfg.secondary_gain * np.array(cfg.w3, dtype=float)
        vb, wb = kin.config.base_max_linear_speed, kin.config.base_max_angular_speed
        arm = kin.config.arm
        ksqrt = k * np.sqrt(w2)
        zarm = -ksqrt
        zarm[:3] = 0.0
        # the kernel's constant tables (layouts in obstaware.control.kernels)
        self._joint = np.ascontiguousarray(
            np.vstack(
                [
                    ksqrt,
                    1.0 / (k * k * w2),
                    k * k * w2,
                    w3x2,
                    [0.0, 0.0, 0.0, *cfg.q_def],
                    [-math.inf] * 3 + list(arm.q_min),
                    [math.inf] * 3 + list(arm.q_max),
                    [vb, vb, wb, *arm.qdot_max],
                    zarm,
                ]
            )
        )
        self._task = np.array([[math.sqrt(v) for v in cfg.w1], [float(v) for v in cfg.gain]])
        m = cfg.base_speed_sides // 2
        A = np.zeros((m, n))
        for j in range(m):
            A[j, 0], A[j, 1] = math.cos(math.pi * j / m), math.sin(math.pi * j / m)
        self._A = A
        self._poly = np.ascontiguousarray(A[:, :2])
        self._polygon_radius = vb * math.cos(math.pi / cfg.base_speed_sides)
        self._poly_bound = self._polygon_radius - _MARGIN
        self._scal = np.array(
            [
                cfg.position_limit_gain,
                _MARGIN,
                self._poly_bound,
                1.0 if np.any(w3x2[3:]) else 0.0,
                _REGULARISATION,
                _ACTIVE_TOLERANCE,
            ]
        )
        self._links, self._frames = kin._kernel_links, kin._kernel_frames
        # per-call buffers: the kernel's input and output, the QP's H and f; the solver's
        # bounds (box tightened by _MARGIN so that its feasibility tolerance, 1e-6 for
        # daqp, can never take the result past the true bound, then the polygon rows)
        self._inp = np.zeros(n + 22)
        self._out = np.zeros(n + 21)
        self._H = np.zeros((n, n))
        self._f = np.zeros(n)
        lb, ub = self.bounds(np.zeros(n), 1.0)
        bl, bu = _tightened(lb, ub)
        self._bu = np.concatenate([bu, np.full(m, self._poly_bound)])
        self._bl = np.concatenate([bl, np.full(m, -self._poly_bound)])
        self._H[:] = self._joint[0] ** 2 * np.eye(n) + np.eye(n)
        self._backend = self._make_backend(cfg.solver)
        # the bounds the solver holds differ from _bu/_bl (they changed while it was skipped)
        self._solver_bounds_stale = False
        # unconstrained shortcut: tried while the last result was strictly inside the
        # bounds; after a step with an active bound the solver runs until it is released
        self._shortcut = cfg.unconstrained_shortcut
        self._try_shortcut = True
        self._iterations = 0
        self._step = _kernel.clik_step
        self._args = (
            self._links,
            self._frames,
            self._joint,
            self._task,
            self._poly,
            self._scal,
            self._inp,
            self._out,
            self._bl,
            self._bu,
            self._H,
            self._f,
        )

    @property
    def last_error(self) -> np.ndarray:
        """Pose error ``x_d - x`` of the last step, ``[p_d - p; log(R_d R^T)]`` [m, rad], (6,)."""
        return self._out[self.n : self.n + 6].copy()

    @property
    def solver(self) -> str:
        """Name of the QP solver in use."""
        return self._backend.name

    @property
    def last_iterations(self) -> int:
        """Active-set iterations of the last solve (0 when the unconstrained minimiser was
        within every bound, so that no solver had to run)."""
        return self._iterations

    @property
    def polygon_radius(self) -> float:
        """Inscribed radius of the base speed polygon [m/s] (below the base speed limit)."""
        return self._polygon_radius

    def bounds(self, q: npt.ArrayLike, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The speed bounds (lower, upper), each shape (n,), the QP uses at ``q`` for ``dt``.

        The joint and base speed limits, and the position limits as speed bounds that cover
        at most ``position_limit_gain`` of the remaining way within ``dt`` (never below 0).
        """
        qs = np.array(self.kinematics._as_list(q))
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise DataError(f"dt must be finite and > 0 [s], got {dt!r}")
        lb, ub = np.empty(self.n), np.empty(self.n)
        _kernel.speed_bounds(self._joint, float(self._scal[0]), qs, dt, lb, ub)
        return lb, ub

    def compute_velocity(
        self, q: npt.ArrayLike, T_d: npt.ArrayLike, xd_dot: npt.ArrayLike, dt: float
    ) -> np.ndarray:
        """One CLIK step.

        Args:
            q: ``[x, y, yaw, q1 .. qn]`` [m, m, rad, rad ...], shape (n,).
            T_d: Desired end-effector pose in the world frame, shape (4, 4).
            xd_dot: Desired twist ``[v; w]`` in the world frame [m/s, rad/s], shape (6,).
            dt: Control period [s] (> 0): the position-limit bounds stop within it.

        Returns:
            ``qdot`` [m/s, m/s, rad/s, rad/s ...], shape (n,): the base entries are
            **world-frame** velocities (see :func:`base_twist_body_from_world`). Within
            every bound.

        Raises:
            DataError: malformed or non-finite input.
            QPSolverError: the solver failed.
        """
        qs = self.kinematics._as_list(q)
        Td = check_pose(T_d, "T_d")
        xd = np.asarray(xd_dot, dtype=float)
        if xd.shape != (6,) or not np.isfinite(xd).all():
            raise DataError(f"xd_dot must be 6 finite numbers, got {xd_dot!r}")
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise DataError(f"dt must be finite and > 0 [s], got {dt!r}")
        p_d = Td[:3, 3].tolist()
        R_d = Td[:3, :3].reshape(-1).tolist()
        return self._solve([*qs, *p_d, *R_d, *xd.tolist(), dt, math.inf, 0.0])

    # ------------------------------------------------------------------ internals
    def _make_backend(self, solver: str) -> _DaqpBackend | _QuadprogBackend:
        tried = ("daqp", "quadprog") if solver == "auto" else (solver,)
        for name in tried:
            try:
                if name == "daqp":
                    return _DaqpBackend(self._H, self._f, self._A, self._bu, self._bl)
                return _QuadprogBackend(self.n, self._A)
            except ImportError:
                continue
        raise MissingDependencyError(
            f"QP solver {solver!r} is not installed (tried {list(tried)}); "
            "install it with: pip install obstaware[qp]"
        )

    def _solve(self, values: list[float]) -> np.ndarray:
        """The step on validated inputs: ``values`` is the kernel's input without its last
        entry (``q``, ``p_d``, ``R_d`` row-major, ``xd_dot``, dt, leash [m], anchor 0/1; see
        :mod:`obstaware.control.kernels`). Returns qdot (a fresh array); the kernel's
        output (pose error, measured pose, leashed ``p_d``) stays in ``self._out``."""
        inp = self._inp
        inp[:-1] = values
        inp[-1] = self._shortcut and self._try_shortcut
        return self._finish(self._step(*self._args))

    def _finish(self, code: int) -> np.ndarray:
        """What follows the kernel (code: its return): the solver if it must run. Returns
        qdot (a fresh array) and leaves it in ``self._out[:n]`` too."""
        n = self.n
        if code == _kernel.PROJECTION_FAILED:
            raise QPSolverError(
                "null-space projection failed: J W2^-1 J^T is not positive definite even "
                f"with {_REGULARISATION} on its diagonal (q = {self._inp[:n].tolist()})"
            )
        if code < 0:
            raise QPSolverError(
                f"the step overflowed (kernel code {code}); inputs too large: "
                f"{self._inp.tolist()}"
            )
        changed = code & _kernel.BOUNDS_CHANGED != 0
        if not code & _kernel.NEEDS_SOLVER:
            self._solver_bounds_stale = self._solver_bounds_stale or changed
            self._iterations = 0
            return self._out[:n].copy()
        changed = changed or self._solver_bounds_stale
        self._solver_bounds_stale = False
        backend = self._backend
        qdot = backend.solve(self._H, self._f, self._bu, self._bl, changed)
        self._iterations = backend.iterations
        if not math.isfinite(sum(qdot.tolist())):
            raise QPSolverError(f"{backend.name} returned a non-finite solution {qdot.tolist()}")
        self._out[:n] = qdot
        if self._shortcut:
            self._try_shortcut = _kernel.strictly_inside(
                qdot, self._bl, self._bu, self._poly, self._poly_bound, _ACTIVE_TOLERANCE
            )
        return qdot.copy()
