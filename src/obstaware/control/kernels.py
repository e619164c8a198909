r"""The compiled kernels of the Collaborative Carrying Module, all in one file.

They are compiled with numba (:mod:`obstaware._jit`) and call each other; numba's disk
cache notices a change to the file a kernel is in but not to the files of the kernels it
calls, so every kernel of the control step lives here.

* :func:`admittance_step`, :func:`blender_step`, :func:`reference_advance`: the state
  updates of :class:`~obstaware.control.admittance.AdmittanceController`,
  :class:`~obstaware.control.blending.AdaptiveBlender` and
  :class:`~obstaware.control.reference.ReferenceGenerator` on their state arrays (layouts
  with each function);
* :func:`clik_step`: one whole-body CLIK step (below);
* :func:`carrier_step`: all of them in order, the body of
  :meth:`~obstaware.control.carrier.CollaborativeCarrier.step`.

CLIK step. One call does, for ``q = [x, y, yaw, q1 .. qn]``: the forward kinematics and the
world-frame geometric Jacobian of the base-plus-arm chain, the reference's leash (or its
anchoring at the measured pose), the pose error ``[p_d - p; log(R_d R^T)]``, the speed
bounds, the null-space projection of the secondary task, and the QP's unconstrained
minimiser. When that minimiser lies within every bound it *is* the QP's solution (the
problem is strictly convex) and no solver has to run; otherwise the kernel leaves the
QP's ``H`` and ``f`` for the solver. The Python side (:class:`WholeBodyCLIK`) packs the
constants once and calls the kernel with preallocated buffers, so that a step costs one
dispatch instead of dozens of numpy calls.

Notation (module docstring of :mod:`obstaware.control.clik`): ``Js = sqrt(W1) J``,
``W = k^2 W2``, ``q0 = 2 c W3 (q_def - q)``, ``G = Js W^-1 Js^T`` (6 x 6),
``t = sqrt(W1) (xd_dot + K (x_d - x))``. The unconstrained minimiser is
``q0 + W^-1 Js^T ((G + I)^-1 t - G^-1 Js q0)`` (push-through identity), and the QP is
``H = S^T S``, ``f = S^T z`` with ``S = [Js; k sqrt(W2)]`` and
``z = [G^-1 Js q0 - t; 0 (base); -k sqrt(W2) q0 (arm)]``.

Array layouts (built by :func:`pack_constants`; ``n`` coordinates, ``n - 3`` arm joints):

``links`` (n - 3, 5)
    Standard DH rows ``(theta_offset, d, a, cos alpha, sin alpha)`` [rad, m, m, -, -].
``frames`` (2, 12)
    Arm mount on the base, then tool on the flange: rotation row-major (9), then
    translation (3) [m].
``joint`` (9, n)
    Rows: ``k sqrt(W2)``, ``1 / (k^2 W2)``, ``k^2 W2``, ``2 c W3``, ``q_def`` (0 for the base),
    lower and upper position limits [m or rad] (infinite for the base), speed limits
    [m/s or rad/s], ``-k sqrt(W2)`` zeroed on the base (the arm rows of ``z``).
``task`` (2, 6)
    ``sqrt(W1)`` and the gain ``K`` per twist row.
``poly`` (m, 2)
    Unit normals of the base speed polygon's edge pairs ``(cos, sin)``.
``scal`` (6,)
    ``position_limit_gain``, bound margin [m/s, rad/s], polygon bound (inscribed radius
    minus margin) [m/s], whether the secondary task is on (0/1), Cholesky regularisation,
    active-bound tolerance [m/s, rad/s].

Per call, ``inp`` (n + 22): ``q`` (n), ``p_d`` (3) [m], ``R_d`` row-major (9),
``xd_dot`` (6) [m/s, rad/s], ``dt`` for the position-limit bounds [s], the leash on
``|p_d - p|`` [m] (``inf``: none), anchor (1: set the reference to the measured pose),
try the shortcut (0/1). ``out`` (n + 21): ``qdot`` (n), pose error (6), the measured pose
(position 3, rotation row-major 9), the (leashed or anchored) ``p_d`` (3).
``lower``/``upper`` (n + m) are the bounds handed to the solver, the box tightened by the
margin then the polygon rows: the kernel rewrites the box part.

Return code: bit 0 set when the solver must run (``H`` and ``f`` are filled), bit 1 when
the box bounds changed this call; ``-1`` when the null-space projection failed, ``-4``
when the closed form overflowed (absurdly large inputs).
"""

from __future__ import annotations

import math

import numpy as np

from obstaware._jit import njit

__all__ = [
    "NEEDS_ROOM",
    "INVALID_INPUT",
    "admittance_step",
    "blender_step",
    "carrier_step",
    "reference_advance",
    "NEEDS_SOLVER",
    "BOUNDS_CHANGED",
    "PROJECTION_FAILED",
    "NOT_FINITE",
    "clik_step",
    "fk_jacobian",
    "leash",
    "log_rotation",
    "speed_bounds",
    "strictly_inside",
]

NEEDS_SOLVER = 1
BOUNDS_CHANGED = 2
PROJECTION_FAILED = -1
NOT_FINITE = -4  # the step's arithmetic overflowed (inputs finite but absurdly large)

# rows of the ``joint`` table
J_KSQRT_W2, J_INV_W, J_W, J_W3X2, J_QDEF, J_QMIN, J_QMAX, J_VMAX, J_ZARM = range(9)


@njit
def fk_jacobian(
    links: np.ndarray, frames: np.ndarray, q: np.ndarray, pose: np.ndarray, J: np.ndarray
) -> None:
    """End-effector pose (``pose`` (12,): position, rotation row-major) and the world-frame
    geometric Jacobian ``J`` (6, n) of ``q`` (n,), written in place.

    Joint ``i`` turns about ``z_{i-1}`` through ``o_{i-1}``: column
    ``[z_{i-1} x (p - o_{i-1}); z_{i-1}]``; the base columns are ``d/dx``, ``d/dy`` and
    ``d/dyaw`` of the world pose.
    """
    na = links.shape[0]
    c = math.cos(q[2])
    s = math.sin(q[2])
    m = frames[0]
    # arm frame 0 in the world: Rz(yaw) R_mount, origin p_base + Rz(yaw) p_mount
    X0 = c * m[0] - s * m[3]
    X1 = s * m[0] + c * m[3]
    X2 = m[6]
    Y0 = c * m[1] - s * m[4]
    Y1 = s * m[1] + c * m[4]
    Y2 = m[7]
    Z0 = c * m[2] - s * m[5]
    Z1 = s * m[2] + c * m[5]
    Z2 = m[8]
    p0 = q[0] + c * m[9] - s * m[10]
    p1 = q[1] + s * m[9] + c * m[10]
    p2 = m[11]
    axes = np.empty((na, 6))  # z_{i-1} and o_{i-1} per joint
    for i in range(na):
        axes[i, 0] = Z0
        axes[i, 1] = Z1
        axes[i, 2] = Z2
        axes[i, 3] = p0
        axes[i, 4] = p1
        axes[i, 5] = p2
        th = q[3 + i] + links[i, 0]
        d = links[i, 1]
        a = links[i, 2]
        ca = links[i, 3]
        sa = links[i, 4]
        ct = math.cos(th)
        st = math.sin(th)
        # Rz(theta): x' = c x + s y, y' = c y - s x
        nX0 = ct * X0 + st * Y0
        nX1 = ct * X1 + st * Y1
        nX2 = ct * X2 + st * Y2
        nY0 = ct * Y0 - st * X0
        nY1 = ct * Y1 - st * X1
        nY2 = ct * Y2 - st * X2
        X0, X1, X2 = nX0, nX1, nX2
        # Tz(d) Tx(a)
        p0 += d * Z0 + a * X0
        p1 += d * Z1 + a * X1
        p2 += d * Z2 + a * X2
        # Rx(alpha): y'' = ca y' + sa z, z'' = ca z - sa y'
        Y0 = ca * nY0 + sa * Z0
        Y1 = ca * nY1 + sa * Z1
        Y2 = ca * nY2 + sa * Z2
        Z0, Z1, Z2 = ca * Z0 - sa * nY0, ca * Z1 - sa * nY1, ca * Z2 - sa * nY2
    t = frames[1]
    p0 += t[9] * X0 + t[10] * Y0 + t[11] * Z0
    p1 += t[9] * X1 + t[10] * Y1 + t[11] * Z1
    p2 += t[9] * X2 + t[10] * Y2 + t[11] * Z2
    pose[0] = p0
    pose[1] = p1
    pose[2] = p2
    # R_world_ee = [X Y Z] R_tool
    for j in range(3):
        pose[3 + j] = X0 * t[j] + Y0 * t[3 + j] + Z0 * t[6 + j]
        pose[6 + j] = X1 * t[j] + Y1 * t[3 + j] + Z1 * t[6 + j]
        pose[9 + j] = X2 * t[j] + Y2 * t[3 + j] + Z2 * t[6 + j]
    for r in range(6):
        for k in range(3):
            J[r, k] = 0.0
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[0, 2] = q[1] - p1
    J[1, 2] = p0 - q[0]
    J[5, 2] = 1.0
    for i in range(na):
        z0, z1, z2 = axes[i, 0], axes[i, 1], axes[i, 2]
        r0, r1, r2 = p0 - axes[i, 3], p1 - axes[i, 4], p2 - axes[i, 5]
        J[0, 3 + i] = z1 * r2 - z2 * r1
        J[1, 3 + i] = z2 * r0 - z0 * r2
        J[2, 3 + i] = z0 * r1 - z1 * r0
        J[3, 3 + i] = z0
        J[4, 3 + i] = z1
        J[5, 3 + i] = z2


@njit
def leash(p: np.ndarray, x: float, y: float, z: float, max_distance: float) -> bool:
    """Pull ``p`` (3,) to within ``max_distance`` [m] of ``(x, y, z)``; True if it had to."""
    dx, dy, dz = p[0] - x, p[1] - y, p[2] - z
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= max_distance:
        return False
    h = max_distance / dist
    p[0], p[1], p[2] = x + h * dx, y + h * dy, z + h * dz
    return True


@njit
def speed_bounds(
    joint: np.ndarray, limit_gain: float, q: np.ndarray, dt: float, lb: np.ndarray, ub: np.ndarray
) -> None:
    """Speed bounds over ``q`` for a step of ``dt`` [s]: the speed limits, and the position
    limits as bounds that cover at most ``limit_gain`` of the remaining way (never past 0)."""
    g = limit_gain / dt
    for j in range(q.shape[0]):
        vmax = joint[J_VMAX, j]
        hi = g * (joint[J_QMAX, j] - q[j])
        lo = g * (joint[J_QMIN, j] - q[j])
        # a base coordinate has infinite limits: inf/-inf here, clipped to +-vmax below
        ub[j] = vmax if hi > vmax else (0.0 if hi < 0.0 else hi)
        lb[j] = -vmax if lo < -vmax else (0.0 if lo > 0.0 else lo)


@njit
def _cholesky_solve(A: np.ndarray, b: np.ndarray, L: np.ndarray, shift: float) -> bool:
    """Solve ``(A + shift I) x = b`` for a symmetric positive definite ``A`` (m, m) into
    ``b``, with ``L`` as scratch; False (``b`` unchanged) when it does not factorise."""
    m = A.shape[0]
    for i in range(m):
        for j in range(i + 1):
            acc = A[i, j] + (shift if i == j else 0.0)
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                if not acc > 0.0:  # NaN too
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    for i in range(m):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc / L[i, i]
    for i in range(m - 1, -1, -1):  # L^T x = y
        acc = b[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * b[k]
        b[i] = acc / L[i, i]
    return True


@njit
def log_rotation(
    e00: float,
    e01: float,
    e02: float,
    e10: float,
    e11: float,
    e12: float,
    e20: float,
    e21: float,
    e22: float,
    w: np.ndarray,
) -> None:
    """Rotation vector (axis times angle in [0, pi]) of a rotation matrix, into ``w`` (3,)."""
    vx, vy, vz = e21 - e12, e02 - e20, e10 - e01  # 2 sin(theta) axis
    c = 0.5 * (e00 + e11 + e22 - 1.0)
    if c > 1.0 - 1e-10:  # theta ~ 0: theta / (2 sin theta) -> 1/2 + theta^2 / 12
        h = 0.5 + (1.0 - c) / 6.0
        w[0], w[1], w[2] = h * vx, h * vy, h * vz
        return
    if c > -0.99:
        theta = math.acos(c)
        h = 0.5 * theta / math.sin(theta)
        w[0], w[1], w[2] = h * vx, h * vy, h * vz
        return
    # theta near pi: sin(theta) is small; the axis from the symmetric part
    c = max(c, -1.0)
    theta = math.acos(c)
    omc = 1.0 - c
    sym = np.empty((3, 3))
    sym[0, 0], sym[0, 1], sym[0, 2] = e00, e01, e02
    sym[1, 0], sym[1, 1], sym[1, 2] = e10, e11, e12
    sym[2, 0], sym[2, 1], sym[2, 2] = e20, e21, e22
    i = 0
    if sym[1, 1] > sym[i, i]:
        i = 1
    if sym[2, 2] > sym[i, i]:
        i = 2
    a = np.zeros(3)
    a[i] = math.sqrt(max((sym[i, i] - c) / omc, 0.0))
    for j in range(3):
        if j != i:
            a[j] = (sym[i, j] + sym[j, i]) / (2.0 * omc * a[i])
    if a[0] * vx + a[1] * vy + a[2] * vz < 0.0:  # the sign sin(theta) axis has
        a[0], a[1], a[2] = -a[0], -a[1], -a[2]
    k = theta / math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    w[0], w[1], w[2] = a[0] * k, a[1] * k, a[2] * k


@njit
def _within(
    x: np.ndarray, lower: np.ndarray, upper: np.ndarray, poly: np.ndarray, lim: float, tol: float
) -> bool:
    """``x`` within the box (``tol`` inside it) and the base speed polygon (NaN: no)."""
    n = x.shape[0]
    for j in range(n):
        if not (lower[j] + tol <= x[j] <= upper[j] - tol):
            return False
    vx, vy = x[0], x[1]
    if vx * vx + vy * vy <= lim * lim:  # inside the inscribed disc: inside the polygon
        return True
    for r in range(poly.shape[0]):
        a = poly[r, 0] * vx + poly[r, 1] * vy
        if not -lim <= a <= lim:
            return False
    return True


@njit
def strictly_inside(
    x: np.ndarray, lower: np.ndarray, upper: np.ndarray, poly: np.ndarray, lim: float, tol: float
) -> bool:
    """Whether ``x`` (n,) is more than ``tol`` inside every bound: box ``lower``/``upper``
    (their first n entries) and the polygon rows ``poly`` with bound ``lim``."""
    return _within(x, lower, upper, poly, lim - tol, tol)


@njit
def clik_step(
    links: np.ndarray,
    frames: np.ndarray,
    joint: np.ndarray,
    task: np.ndarray,
    poly: np.ndarray,
    scal: np.ndarray,
    inp: np.ndarray,
    out: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    H: np.ndarray,
    f: np.ndarray,
) -> int:
    """One CLIK step on packed arrays (layouts in the module docstring)."""
    n = joint.shape[1]
    q = inp[:n]
    pose = out[n + 6 : n + 18]
    J = np.empty((6, n))
    fk_jacobian(links, frames, q, pose, J)
    # -- the reference: anchored at the measured pose, or kept on its leash
    pd = out[n + 18 : n + 21]
    R_d = np.empty(9)
    if inp[n + 20] != 0.0:
        for k in range(3):
            pd[k] = pose[k]
        for k in range(9):
            R_d[k] = pose[3 + k]
    else:
        for k in range(3):
            pd[k] = inp[n + k]
        for k in range(9):
            R_d[k] = inp[n + 3 + k]
        leash(pd, pose[0], pose[1], pose[2], inp[n + 19])
    # -- pose error [p_d - p; log(R_d R^T)]
    err = out[n : n + 6]
    for k in range(3):
        err[k] = pd[k] - pose[k]
    E = np.empty(9)
    for i in range(3):
        for j in range(3):
            E[3 * i + j] = (
                R_d[3 * i] * pose[3 + 3 * j]
                + R_d[3 * i + 1] * pose[4 + 3 * j]
                + R_d[3 * i + 2] * pose[5 + 3 * j]
            )
    w = np.empty(3)
    log_rotation(E[0], E[1], E[2], E[3], E[4], E[5], E[6], E[7], E[8], w)
    err[3], err[4], err[5] = w[0], w[1], w[2]
    # -- weighted task t = sqrt(W1) (xd_dot + K err), Js = sqrt(W1) J, q0, B = Js W^-1
    t = np.empty(6)
    for r in range(6):
        t[r] = task[0, r] * (inp[n + 12 + r] + task[1, r] * err[r])
    Js = np.empty((6, n))
    B = np.empty((6, n))
    q0 = np.empty(n)
    for j in range(n):
        q0[j] = joint[J_W3X2, j] * (joint[J_QDEF, j] - q[j])
        iw = joint[J_INV_W, j]
        for r in range(6):
            v = task[0, r] * J[r, j]
            Js[r, j] = v
            B[r, j] = v * iw
    # G = Js W^-1 Js^T, r = Js q0
    G = np.empty((6, 6))
    for a in range(6):
        for b in range(a + 1):
            acc = 0.0
            for j in range(n):
                acc += B[a, j] * Js[b, j]
            G[a, b] = acc
            G[b, a] = acc
    L = np.empty((6, 6))
    u = np.zeros(6)
    exact = True
    if scal[3] != 0.0:
        for r in range(6):
            acc = 0.0
            for j in range(n):
                acc += Js[r, j] * q0[j]
            u[r] = acc
        if not _cholesky_solve(G, u, L, 0.0):  # exactly singular J: regularise
            exact = False
            if not _cholesky_solve(G, u, L, scal[4]):
                return PROJECTION_FAILED
    # -- bounds, tightened by the margin (a band narrower than two margins: its middle)
    lb = np.empty(n)
    ub = np.empty(n)
    speed_bounds(joint, scal[0], q, inp[n + 18], lb, ub)
    margin = scal[1]
    changed = False
    for j in range(n):
        lo, hi = lb[j], ub[j]
        if hi - lo > 2.0 * margin:
            lo, hi = lo + margin, hi - margin
        else:
            lo = hi = 0.5 * (lo + hi)
        if lo != lower[j] or hi != upper[j]:
            changed = True
            lower[j] = lo
            upper[j] = hi
    code = BOUNDS_CHANGED if changed else 0
    qdot = out[:n]
    # -- the unconstrained minimiser q0 + W^-1 Js^T ((G + I)^-1 t - u), if within bounds
    if inp[n + 21] != 0.0 and exact:
        v = t.copy()
        if _cholesky_solve(G, v, L, 1.0):
            for j in range(n):
                acc = q0[j]
                for r in range(6):
                    acc += B[r, j] * (v[r] - u[r])
                qdot[j] = acc
            if _within(qdot, lower, upper, poly, scal[2], 0.0):
                return code
            for j in range(n):
                if not math.isfinite(qdot[j]):  # finite inputs, overflowing arithmetic
                    return NOT_FINITE
    # -- the QP: H = S^T S (S = [Js; k sqrt(W2)]), f = S^T z
    for a in range(n):
        for b in range(a + 1):
            acc = 0.0
            for r in range(6):
                acc += Js[r, a] * Js[r, b]
            H[a, b] = acc
            H[b, a] = acc
        ks = joint[J_KSQRT_W2, a]
        H[a, a] += ks * ks
    for j in range(n):
        acc = 0.0
        for r in range(6):
            acc += Js[r, j] * (u[r] - t[r])
        f[j] = acc + joint[J_KSQRT_W2, j] * joint[J_ZARM, j] * q0[j]
    return code | NEEDS_SOLVER


# ---------------------------------------------------------------------- admittance
# state array of AdmittanceController (A_SIZE floats)
A_TAU = 0  # (3) time constants M/D [s], 0: a pure damper
A_INV_D = 3  # (3) 1 / D [m/(N s)]
A_OMEGA = 6  # low-pass cut-off 2 pi f_c [rad/s], 0: no filter
A_DEADBAND = 7  # [N]
A_BIAS = 8  # (3) tare [N]
A_V = 11  # (3) v_adm [m/s]
A_FILT = 14  # (3) low-pass state [N]
A_HAS_FILT = 17  # 1 once the filter has a sample
A_USED = 18  # (3) the force last used [N]
A_SIZE = 21


@njit
def admittance_step(s: np.ndarray, fx: float, fy: float, fz: float, dt: float) -> None:
    """Tare, low-pass, deadband, then the exact zero-order-hold admittance over ``dt``
    [s]; the new ``v_adm`` is in ``s[A_V:A_V + 3]``."""
    fx -= s[A_BIAS]
    fy -= s[A_BIAS + 1]
    fz -= s[A_BIAS + 2]
    if s[A_OMEGA] > 0.0:
        if s[A_HAS_FILT] == 0.0:  # start at the first sample: no ramp-in
            s[A_FILT], s[A_FILT + 1], s[A_FILT + 2] = fx, fy, fz
            s[A_HAS_FILT] = 1.0
        b = math.exp(-s[A_OMEGA] * dt)
        fx = fx + b * (s[A_FILT] - fx)
        fy = fy + b * (s[A_FILT + 1] - fy)
        fz = fz + b * (s[A_FILT + 2] - fz)
        s[A_FILT], s[A_FILT + 1], s[A_FILT + 2] = fx, fy, fz
    deadband = s[A_DEADBAND]
    if deadband > 0.0:
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        scale = 1.0 - deadband / norm if norm > deadband else 0.0
        fx, fy, fz = fx * scale, fy * scale, fz * scale
    s[A_USED], s[A_USED + 1], s[A_USED + 2] = fx, fy, fz
    force = (fx, fy, fz)
    for k in range(3):
        tau = s[A_TAU + k]
        a = math.exp(-dt / tau) if tau > 0.0 else 0.0
        target = force[k] * s[A_INV_D + k]
        s[A_V + k] = target + a * (s[A_V + k] - target)


# ---------------------------------------------------------------------- blender
# state array of AdaptiveBlender (B_SIZE floats) and its ring of samples: row
# (stamp, running integrals of v_adm and v_h since reset (6), v_adm and v_h (6))
B_WINDOW = 0  # W_l [s]
B_EPS = 1  # epsilon [m]
B_HEAD = 2  # ring index of the oldest sample
B_COUNT = 3  # samples in the ring
B_ALPHA = 4  # the last alpha
B_DISP = 5  # (6) the last window's integrals of v_adm and v_h [m]
B_SIZE = 11
BLENDER_FULL = -1.0
BLENDER_BACKWARDS = -2.0


@njit
def blender_full(s: np.ndarray, ring: np.ndarray, stamp: float) -> bool:
    """Whether a sample at ``stamp`` would not fit in ``ring`` (then grow it first)."""
    count = int(s[B_COUNT])
    if count < ring.shape[0]:
        return False
    last = (int(s[B_HEAD]) + count - 1) % ring.shape[0]
    return stamp != ring[last, 0]


@njit
def blender_step(
    s: np.ndarray,
    ring: np.ndarray,
    ax: float,
    ay: float,
    az: float,
    hx: float,
    hy: float,
    hz: float,
    stamp: float,
) -> float:
    """Add a sample and return alpha over the window (trapezoid rule, the window's left
    edge cutting an interval integrated with the velocity linear in it); nothing changes
    and the result is ``BLENDER_FULL`` when the ring has no room (grow it and call again),
    ``BLENDER_BACKWARDS`` when ``stamp`` is before the last sample's."""
    cap = ring.shape[0]
    vel = (ax, ay, az, hx, hy, hz)
    count = int(s[B_COUNT])
    if count > 0:
        if stamp < ring[(int(s[B_HEAD]) + count - 1) % cap, 0]:
            return BLENDER_BACKWARDS
        if blender_full(s, ring, stamp):
            return BLENDER_FULL
    if count == 0:
        ring[0, 0] = stamp
        for k in range(6):
            ring[0, 1 + k] = 0.0
            ring[0, 7 + k] = vel[k]
            s[B_DISP + k] = 0.0
        s[B_HEAD] = 0.0
        s[B_COUNT] = 1.0
        s[B_ALPHA] = 1.0
        return 1.0
    head = int(s[B_HEAD])
    last = (head + count - 1) % cap
    t0 = ring[last, 0]
    h = 0.5 * (stamp - t0)
    c = np.empty(6)
    for k in range(6):
        c[k] = ring[last, 1 + k] + h * (ring[last, 7 + k] + vel[k])
    if stamp == t0:
        slot = last
    else:
        slot = (head + count) % cap
        count += 1
    ring[slot, 0] = stamp
    for k in range(6):
        ring[slot, 1 + k] = c[k]
        ring[slot, 7 + k] = vel[k]
    start = stamp - s[B_WINDOW]
    while count > 2 and ring[(head + 1) % cap, 0] <= start:
        head = (head + 1) % cap
        count -= 1
    s[B_HEAD] = float(head)
    s[B_COUNT] = float(count)
    old = head
    t_old = ring[old, 0]
    nxt = (head + 1) % cap
    cut = t_old < start and count > 1
    sv = start - t_old
    kk = 0.5 * sv * sv / (ring[nxt, 0] - t_old) if cut else 0.0
    for k in range(6):
        o = ring[old, 1 + k]
        if cut:  # the part of the first interval before the window's start
            w = ring[old, 7 + k]
            o = o + sv * w + kk * (ring[nxt, 7 + k] - w)
        s[B_DISP + k] = c[k] - o
    d = s[B_DISP : B_DISP + 6]
    n_adm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    n_h = math.sqrt(d[3] * d[3] + d[4] * d[4] + d[5] * d[5])
    alpha = 1.0 - n_adm / (n_h + s[B_EPS])
    alpha = 0.0 if alpha < 0.0 else (1.0 if alpha > 1.0 else alpha)
    s[B_ALPHA] = alpha
    return alpha


# ---------------------------------------------------------------------- reference
# state array of ReferenceGenerator (R_SIZE floats)
R_P = 0  # (3) p_d [m]
R_R = 3  # (9) R_d row-major
R_V = 12  # (3) the velocity held over the current period [m/s]
R_SIZE = 15


@njit
def reference_advance(s: np.ndarray, vx: float, vy: float, vz: float, dt: float) -> None:
    """``p_d += v_held dt``, then hold ``v`` for the coming period."""
    for k in range(3):
        s[R_P + k] += s[R_V + k] * dt
    s[R_V], s[R_V + 1], s[R_V + 2] = vx, vy, vz


# ---------------------------------------------------------------------- carrier
NEEDS_ROOM = -2  # the blender's ring is full: grow it and call again (nothing changed)
INVALID_INPUT = -3  # an input is not finite (nothing changed); which one: ``ctl[C_BAD]``

# ``ctl`` (C_SIZE floats): the step's scalars in, and what it reports back
C_STAMP = 0  # [s]
C_DT = 1  # since the previous step [s] (0 on the first)
C_DT_BOUNDS = 2  # for the position-limit bounds [s]
C_LEASH = 3  # max |p_d - p| [m]
C_ANCHOR = 4  # 1: re-anchor the reference at the measured pose
C_HAND = 5  # 0: no hand sample; 1: the hand velocity enters v_d; 2: given but too old
C_TRY = 6  # 1: try the unconstrained shortcut
C_BAD = 7  # out: 1 force, 2 q, 3 hand not finite
C_ALPHA = 8  # out
C_VADM = 9  # (3) out [m/s]
C_VD = 12  # (3) out [m/s]
C_BODY = 15  # (3) out: the base twist in the body frame (when no solver ran)
C_RD = 18  # (9) out: R_d row-major
C_ERR = 27  # (6) out: the pose error [m, rad]
C_PD = 33  # (3) out: p_d [m]
C_SIZE = 36


@njit
def carrier_step(
    adm: np.ndarray,
    blend: np.ndarray,
    ring: np.ndarray,
    ref: np.ndarray,
    force: np.ndarray,
    hand: np.ndarray,
    q: np.ndarray,
    ctl: np.ndarray,
    links: np.ndarray,
    frames: np.ndarray,
    joint: np.ndarray,
    task: np.ndarray,
    poly: np.ndarray,
    scal: np.ndarray,
    inp: np.ndarray,
    out: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    H: np.ndarray,
    f: np.ndarray,
) -> int:
    """Admittance, alpha, reference and CLIK for one step (the carrier's body).

    Returns :func:`clik_step`'s code, or ``NEEDS_ROOM`` / ``INVALID_INPUT`` before any
    state has changed.
    """
    n = q.shape[0]
    use_hand = ctl[C_HAND] == 1.0
    for k in range(3):
        if not math.isfinite(force[k]):
            ctl[C_BAD] = 1.0
            return INVALID_INPUT
    for k in range(n):
        if not math.isfinite(q[k]):
            ctl[C_BAD] = 2.0
            return INVALID_INPUT
    if ctl[C_HAND] != 0.0:  # a sample was given: finite even when too old to use
        for k in range(3):
            if not math.isfinite(hand[k]):
                ctl[C_BAD] = 3.0
                return INVALID_INPUT
    stamp = ctl[C_STAMP]
    if blender_full(blend, ring, stamp):
        return NEEDS_ROOM
    ctl[C_BAD] = 0.0
    dt = ctl[C_DT]
    admittance_step(adm, force[0], force[1], force[2], dt)
    ax, ay, az = adm[A_V], adm[A_V + 1], adm[A_V + 2]
    if use_hand:
        hx, hy, hz = hand[0], hand[1], hand[2]
    else:  # admittance only; the window keeps integrating v_h = 0
        hx = hy = hz = 0.0
    alpha = blender_step(blend, ring, ax, ay, az, hx, hy, hz, stamp)
    if not use_hand:
        alpha = 0.0
    vx, vy, vz = ax + alpha * hx, ay + alpha * hy, az + alpha * hz
    anchor = ctl[C_ANCHOR] != 0.0
    if not anchor:
        reference_advance(ref, vx, vy, vz, dt)
    # the CLIK's input: q, p_d, R_d, [v_d; 0], dt, leash, anchor, shortcut
    for k in range(n):
        inp[k] = q[k]
    for k in range(12):
        inp[n + k] = ref[R_P + k]
    inp[n + 12], inp[n + 13], inp[n + 14] = vx, vy, vz
    inp[n + 15] = inp[n + 16] = inp[n + 17] = 0.0
    inp[n + 18] = ctl[C_DT_BOUNDS]
    inp[n + 19] = ctl[C_LEASH]
    inp[n + 20] = ctl[C_ANCHOR]
    inp[n + 21] = ctl[C_TRY]
    code = clik_step(links, frames, joint, task, poly, scal, inp, out, lower, upper, H, f)
    if code < 0:
        return code
    # the reference follows the leash (or the anchor: x_d jumps to the measured pose)
    for k in range(3):
        ref[R_P + k] = out[n + 18 + k]
    if anchor:
        for k in range(9):
            ref[R_R + k] = out[n + 9 + k]
        ref[R_V], ref[R_V + 1], ref[R_V + 2] = vx, vy, vz
    ctl[C_ALPHA] = alpha
    ctl[C_VADM], ctl[C_VADM + 1], ctl[C_VADM + 2] = ax, ay, az
    ctl[C_VD], ctl[C_VD + 1], ctl[C_VD + 2] = vx, vy, vz
    for k in range(9):
        ctl[C_RD + k] = ref[R_R + k]
    for k in range(6):
        ctl[C_ERR + k] = out[n + k]
    for k in range(3):
        ctl[C_PD + k] = ref[R_P + k]
    c, s = math.cos(q[2]), math.sin(q[2])
    bx, by, bw = out[0], out[1], out[2]
    ctl[C_BODY], ctl[C_BODY + 1], ctl[C_BODY + 2] = c * bx + s * by, c * by - s * bx, bw
    return code
