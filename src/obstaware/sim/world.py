"""The simulated world: the room, the obstacles, the robot, the carried box and contacts.

Frames: the world frame is odom (x = the operator's walking direction, y = left, see
:mod:`obstaware.sim.scenario`). The robot's state is the controller's
``q = [x, y, yaw, q1..q6]`` (base pose in odom, then the UR16e joints).

Models (all deliberately simple; see docs/simulation.md):

* Walls are segments, obstacles rectangles standing on the floor.
* The robot is kinematic: each control cycle the controller's joint velocities are
  applied for one period after clipping to the velocity limits (scaled as a whole, so
  the commanded direction is kept) and, if configured, to a base acceleration limit.
* The carried box is a rigid rectangle whose near side is held by the operator's
  hands, oriented towards the robot's gripper. The box transmits force between the
  hands and the gripper as a stiff spring-damper; that force is what the F/T sensor
  measures (the box's weight is tared away, as on the real robot).
* Contacts: the base outline, the carried box and the operator's body against every
  obstacle and wall (exact polygon distances with shapely, vectorised over all pairs). The arm is above
  the obstacles and is not checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from obstaware._jit import njit
from obstaware.errors import ConfigurationError
from obstaware.sim.scenario import CarriedBox, RobotModel, Scenario

__all__ = [
    "BoxCoupling",
    "Contact",
    "RobotBody",
    "StaticWorld",
    "box_corners",
    "box_outline",
    "rectangle",
    "rectangle_floats",
]


_UNIT_RECT = ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))


def rectangle_floats(cx: float, cy: float, yaw: float, length: float,
                     width: float) -> tuple[float, float, float, float, float, float, float, float]:
    """:func:`rectangle` as eight floats ``x0, y0, .., x3, y3`` [m] (no array: a dozen
    float operations cost less than the numpy calls)."""
    c, s = math.cos(yaw), math.sin(yaw)
    (ax, ay), (bx, by), (ex, ey), (dx, dy) = _UNIT_RECT
    ax, bx, ex, dx = ax * length, bx * length, ex * length, dx * length
    ay, by, ey, dy = ay * width, by * width, ey * width, dy * width
    return (cx + c * ax - s * ay, cy + s * ax + c * ay, cx + c * bx - s * by, cy + s * bx + c * by,
            cx + c * ex - s * ey, cy + s * ex + c * ey, cx + c * dx - s * dy, cy + s * dx + c * dy)


def rectangle(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2), counter-clockwise, of a rectangle centred at (cx, cy), length along ``yaw``."""
    return np.array(rectangle_floats(cx, cy, yaw, length, width)).reshape(4, 2)


def box_corners(hx: float, hy: float, gx: float, gy: float, box: CarriedBox,
                operator_yaw: float) -> tuple[float, float, float, float, float, float, float, float]:
    """:func:`box_outline` as eight floats ``x0, y0, .., x3, y3`` [m], from the hands
    ``(hx, hy)`` and the gripper ``(gx, gy)`` in odom [m]."""
    ux, uy = gx - hx, gy - hy
    n = math.hypot(ux, uy)
    yaw = math.atan2(uy, ux) if n > 1e-6 else operator_yaw
    depth = box.depth
    cx = hx + 0.5 * depth * math.cos(yaw)
    cy = hy + 0.5 * depth * math.sin(yaw)
    return rectangle_floats(cx, cy, yaw, depth, box.width)


def box_outline(p_hand: Sequence[float], p_grip: Sequence[float], box: CarriedBox,
                operator_yaw: float) -> np.ndarray:
    """Corners (4, 2) of the carried box: near side at the hands, pointing at the gripper.

    Args:
        p_hand: the operator's hands (the middle of the box's near side) in odom [m], (2,)+.
        p_grip: the robot's gripper in odom [m], (2,)+.
        box: the box's dimensions.
        operator_yaw: used as the box's direction when hands and gripper coincide [rad].
    """
    return np.array(box_corners(float(p_hand[0]), float(p_hand[1]), float(p_grip[0]),
                                float(p_grip[1]), box, operator_yaw)).reshape(4, 2)


@dataclass(frozen=True)
class Contact:
    """The smallest clearance found by one contact check.

    Attributes:
        clearance: distance [m] between the closest moving part and static object
            (0 when they touch or overlap).
        part: "base", "box" or "operator".
        obstacle: name of the obstacle or wall.
    """

    clearance: float
    part: str
    obstacle: str

    @property
    def collided(self) -> bool:
        return self.clearance <= 0.0


class StaticWorld:
    """Walls and obstacles of a scenario, as segments (for the lasers) and shapes (for contacts).

    Attributes:
        names: one name per static object (obstacles first, then walls).
        heights: the height [m] of each static object.
        segments: (M, 4) ``[ax, ay, bx, by]`` of every wall and box side [m].
        obstacle_corners: list of (4, 2) arrays, one per obstacle.
        wall_segments: (W, 4) the walls only.
    """

    def __init__(self, scenario: Scenario) -> None:
        r = scenario.room
        corners = [(r.x_min, r.y_min), (r.x_max, r.y_min), (r.x_max, r.y_max), (r.x_min, r.y_max)]
        walls = [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]
        wall_names = ["wall (right)", "wall (far end)", "wall (left)", "wall (behind the start)"]
        for i, (a, b) in enumerate(r.extra_walls):
            walls.append((*a, *b))
            wall_names.append(f"wall {i + 5}")
        self.wall_segments = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        self.obstacle_corners = [np.asarray(ob.corners(), dtype=np.float64) for ob in scenario.obstacles]
        self.obstacle_names = [ob.name for ob in scenario.obstacles]
        self.obstacle_heights = [ob.height for ob in scenario.obstacles]
        self.wall_names = wall_names
        self.wall_height = r.height
        self.names = self.obstacle_names + self.wall_names
        self.heights = np.array(self.obstacle_heights + [r.height] * len(walls))
        box_sides = [np.hstack([c, np.roll(c, -1, axis=0)]) for c in self.obstacle_corners]
        self.obstacle_segments = np.vstack(box_sides) if box_sides else np.empty((0, 4))
        self.segments = np.vstack([self.obstacle_segments, self.wall_segments])
        self.one_sided = np.concatenate([np.ones(len(self.obstacle_segments), dtype=bool),
                                         np.zeros(len(self.wall_segments), dtype=bool)])
        geoms = [shapely.Polygon(c) for c in self.obstacle_corners]
        geoms += [shapely.LineString([(w[0], w[1]), (w[2], w[3])]) for w in self.wall_segments]
        self.geometries = np.array(geoms, dtype=object)
        for g in self.geometries:
            shapely.prepare(g)

    def seen_at(self, z: float) -> tuple[np.ndarray, np.ndarray]:
        """Sides cut by a horizontal scan plane at height ``z`` [m] and their one-sided mask."""
        keep = np.concatenate([np.repeat(np.array(self.obstacle_heights, dtype=float) >= z, 4),
                               np.full(len(self.wall_segments), self.wall_height >= z)])
        return self.segments[keep], self.one_sided[keep]

    def clearances(self, parts: dict[str, np.ndarray], part_z: dict[str, tuple[float, float]]) -> Contact:
        """Smallest distance between the moving parts and the static objects.

        Args:
            parts: name -> corners (N, 2) of each moving part in odom [m].
            part_z: name -> (bottom, top) height of each part [m]; a part passes over
                an obstacle lower than its bottom.
        """
        names = list(parts)
        polys = shapely.polygons(np.stack([parts[n] for n in names]))
        d = shapely.distance(polys[:, None], self.geometries[None, :])  # (P, S)
        for i, n in enumerate(names):
            z = part_z.get(n)
            if z is not None:
                d[i, self.heights <= z[0]] = np.inf
        k = int(np.argmin(d))
        i, j = divmod(k, d.shape[1])
        return Contact(float(d[i, j]), names[i], self.names[j])


@njit
def limit_velocities(v: np.ndarray, last_x: float, last_y: float, limits: np.ndarray,
                     out: np.ndarray) -> int:
    """Scale the joint velocities ``v`` as a whole into the robot's limits, into ``out``.

    ``scale = max(1, max_j |v_j| w_j^-1 (yaw and the six arm joints), |v_xy| / v_max)``
    and ``out = v / scale`` (the commanded direction is kept); then, with an acceleration
    limit ``a``, the base's change of velocity from the last period's ``(last_x,
    last_y)`` is clipped to ``a dt``.

    Args:
        v: commanded ``[vx, vy, wz, qd1..qd6]`` (9,) [m/s, rad/s].
        last_x, last_y: the base velocity applied in the previous period [m/s].
        limits: ``[1 / w_yaw, 1 / w_1 .. 1 / w_6 [s/rad], v_max [m/s], a [m/s^2] (inf:
            none), dt [s]]``.
        out: (9,) receives the applied velocities (may be ``v``).

    Returns:
        1 when a limit changed the command, 0 when not, -1 (``out`` untouched) when ``v``
        is not finite.
    """
    for j in range(9):
        if not math.isfinite(v[j]):
            return -1
    ratio = abs(v[2]) * limits[0]
    for j in range(1, 7):
        ratio = max(ratio, abs(v[2 + j]) * limits[j])
    speed = math.hypot(v[0], v[1])
    scale = max(1.0, ratio, speed / limits[7])
    limited = scale > 1.0
    for j in range(9):
        out[j] = v[j] / scale if limited else v[j]
    a_dt = limits[8] * limits[9]
    dvx = out[0] - last_x
    dvy = out[1] - last_y
    n = math.hypot(dvx, dvy)
    if n > a_dt:
        f = a_dt / n
        out[0] = last_x + dvx * f
        out[1] = last_y + dvy * f
        limited = True
    return 1 if limited else 0


@njit
def advance_robot(q: np.ndarray, qdot: np.ndarray, state: np.ndarray, limits: np.ndarray,
                  v: np.ndarray) -> int:
    """One control period of the kinematic robot: ``qdot = limit(v)``, ``q += qdot dt``.

    Args:
        q: ``[x, y, yaw, q1..q6]`` (9,) [m, m, rad, rad..], updated in place.
        qdot: the velocities applied in the last period (9,), replaced by this period's.
        state: ``RobotBody``'s ``[p_ee (3), v_ee (3), limited]``; ``state[6]`` receives
            1.0 when a limit changed the command, else 0.0.
        limits: see :func:`limit_velocities` (``limits[9]`` is the period dt).
        v: the commanded velocities (9,).

    Returns:
        0, or -1 (nothing changed) when ``v`` is not finite.
    """
    status = limit_velocities(v, qdot[0], qdot[1], limits, qdot)
    if status < 0:
        return -1
    state[6] = float(status)
    dt = limits[9]
    for j in range(9):
        q[j] = q[j] + qdot[j] * dt
    return 0


@njit
def move_gripper(state: np.ndarray, x: float, y: float, z: float, inv_dt: float) -> None:
    """The gripper moved to ``(x, y, z)`` [m] in one period: ``v_ee`` is the finite
    difference ``(p - p_ee) / dt`` [m/s] and ``p_ee`` becomes ``p`` (``state`` as in
    :func:`advance_robot`)."""
    state[3] = (x - state[0]) * inv_dt
    state[4] = (y - state[1]) * inv_dt
    state[5] = (z - state[2]) * inv_dt
    state[0] = x
    state[1] = y
    state[2] = z


class RobotBody:
    """The Kairos as a kinematic system: integrates the controller's joint velocities.

    The state lives in three small float64 arrays that the compiled kernels
    (:func:`advance_robot`, :func:`move_gripper`) update in place, so that a loop can
    hand them to a kernel without converting anything; :attr:`q` and :attr:`qdot`
    return copies.

    Args:
        model: outline and velocity limits.
        fk: forward kinematics ``q (9,) -> T_odom_ee (4, 4)``.
        q0: initial ``[x, y, yaw, q1..q6]``.
        dt: control period [s].
        position: optional faster gripper position ``q (list of 9 floats) -> (x, y, z)``
            [m], equal to ``fk(q)[:3, 3]``; used instead of ``fk`` every cycle.

    Raises:
        ConfigurationError: ``q0`` has the wrong shape.
    """

    def __init__(self, model: RobotModel, fk: Callable[[np.ndarray], np.ndarray],
                 q0: np.ndarray, dt: float,
                 position: Callable[[Any], Sequence[float]] | None = None) -> None:
        q0 = np.asarray(q0, dtype=np.float64).reshape(-1)
        if q0.shape != (9,) or not np.all(np.isfinite(q0)):
            raise ConfigurationError(f"robot q0 must be 9 finite numbers [x, y, yaw, q1..q6], got {q0}")
        self.model = model
        self._fk = fk
        self._position_fn = position
        self.dt = float(dt)
        self.inv_dt = 1.0 / self.dt
        #: ``[x, y, yaw, q1..q6]`` now (9,), updated in place
        self.q_now = q0.copy()
        #: the velocities applied in the last period (9,), updated in place
        self.qdot_now = np.zeros(9)
        #: ``[p_ee (3) [m], v_ee (3) [m/s], limited (1.0 / 0.0)]``, updated in place
        self.state = np.zeros(7)
        a_max = math.inf if model.max_base_accel is None else float(model.max_base_accel)
        #: the limits as :func:`limit_velocities` reads them
        self.limits = np.array([1.0 / model.max_base_yaw_rate]
                               + [1.0 / math.radians(w) for w in model.max_arm_joint_speed]
                               + [float(model.max_base_speed), a_max, self.dt])
        self.state[:3] = self._position(self.q_now)

    @property
    def q(self) -> np.ndarray:
        """``[x, y, yaw, q1..q6]`` now, shape (9,) (a copy)."""
        return self.q_now.copy()

    @property
    def qdot(self) -> np.ndarray:
        """The joint velocities applied in the last step, shape (9,) (a copy)."""
        return self.qdot_now.copy()

    @property
    def p_ee(self) -> tuple[float, float, float]:
        """The gripper's position in odom [m]."""
        x, y, z = self.state[:3].tolist()
        return (x, y, z)

    @property
    def v_ee(self) -> tuple[float, float, float]:
        """The gripper's velocity over the last period, odom [m/s]."""
        x, y, z = self.state[3:6].tolist()
        return (x, y, z)

    @property
    def limited(self) -> bool:
        """Whether the velocity limits changed the last command."""
        return bool(self.state[6])

    def position(self, q: Any) -> tuple[float, float, float]:
        """The gripper position ``fk(q)[:3, 3]`` [m] for ``q``: nine floats (a float64 array
        for the compiled chain)."""
        return self._position(q)

    def _position(self, q: Any) -> tuple[float, float, float]:
        if self._position_fn is not None:
            x, y, z = self._position_fn(q)[:3]
            return (x, y, z)
        x, y, z = np.asarray(self._fk(np.array(q)), dtype=np.float64)[:3, 3].tolist()
        return (x, y, z)

    @property
    def base_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the base in odom [m, m, rad]."""
        x, y, yaw = self.q_now[:3].tolist()
        return (x, y, yaw)

    def outline(self) -> np.ndarray:
        """Corners (4, 2) of the base outline in odom [m]."""
        x, y, yaw = self.base_pose
        return rectangle(x, y, yaw, self.model.base_length, self.model.base_width)

    def limit(self, qdot: Sequence[float] | np.ndarray) -> np.ndarray:
        """Scale ``qdot`` as a whole into the velocity (and acceleration) limits."""
        v = nine_floats(qdot)
        out = np.empty(9)
        status = limit_velocities(v, self.qdot_now[0], self.qdot_now[1], self.limits, out)
        if status < 0:
            raise _non_finite(v)
        self.state[6] = float(status)
        return out

    def step(self, qdot: Sequence[float] | np.ndarray) -> np.ndarray:
        """Apply ``qdot`` (after :meth:`limit`) for one control period; returns what was applied."""
        return np.array(self.step_list(qdot))

    def step_list(self, qdot: Sequence[float] | np.ndarray) -> list[float]:
        """:meth:`step`, returning the applied velocities as a list of floats.

        The new joints are ``q + qdot dt``; the gripper moves to the position of the new
        ``q`` and its velocity is the finite difference over the period.
        """
        v = nine_floats(qdot)
        if advance_robot(self.q_now, self.qdot_now, self.state, self.limits, v) < 0:
            raise _non_finite(v)
        x, y, z = self._position(self.q_now)
        move_gripper(self.state, x, y, z, self.inv_dt)
        return self.qdot_now.tolist()  # type: ignore[no-any-return]


_F64 = np.dtype(np.float64)


def nine_floats(qdot: Sequence[float] | np.ndarray) -> np.ndarray:
    """Nine joint velocities as a float64 array (the carrier's own (9,) float64 array as
    it is, without a copy)."""
    if type(qdot) is np.ndarray and qdot.dtype is _F64 and qdot.shape == (9,):
        return qdot
    return np.ascontiguousarray(np.asarray(qdot, dtype=np.float64).reshape(9))


def _non_finite(v: np.ndarray) -> ConfigurationError:
    return ConfigurationError(f"the controller commanded non-finite joint velocities {v}")


class BoxCoupling:
    r"""The carried box as a spring-damper between the operator's hands and the gripper.

    .. math::

        F = K (p_h - p_{ee} - r_0) + D (v_h - v_{ee})

    is the force the box applies on the gripper (what the wrist F/T sensor measures,
    in the world frame); the operator feels ``-F``. ``r_0`` is the hands-to-gripper
    offset at rest, taken at the start and kept in the operator's frame.

    Args:
        box: stiffness and damping.
        p_hand0, p_ee0: hands and gripper at rest (3,) [m].
        operator_yaw0: the operator's heading at rest [rad].
    """

    def __init__(self, box: CarriedBox, p_hand0: Sequence[float], p_ee0: Sequence[float],
                 operator_yaw0: float = 0.0) -> None:
        self.k = box.stiffness
        self.d = box.damping
        r0 = np.asarray(p_hand0, dtype=np.float64) - np.asarray(p_ee0, dtype=np.float64)
        c, s = math.cos(-operator_yaw0), math.sin(-operator_yaw0)
        self._r0_operator = (float(c * r0[0] - s * r0[1]), float(s * r0[0] + c * r0[1]), float(r0[2]))

    def force(self, p_hand: Sequence[float], v_hand: Sequence[float], p_ee: Sequence[float],
              v_ee: Sequence[float], operator_yaw: float = 0.0) -> tuple[float, float, float]:
        """Force (3,) [N] the box applies on the gripper, world frame."""
        rx, ry, rz = self._r0_operator
        return box_force(float(self.k), float(self.d), rx, ry, rz, float(operator_yaw),
                         float(p_hand[0]), float(p_hand[1]), float(p_hand[2]),
                         float(v_hand[0]), float(v_hand[1]), float(v_hand[2]),
                         float(p_ee[0]), float(p_ee[1]), float(p_ee[2]),
                         float(v_ee[0]), float(v_ee[1]), float(v_ee[2]))

    @property
    def params(self) -> np.ndarray:
        """``[K, D, r0_x, r0_y, r0_z]`` (r0 in the operator's frame), as the compiled
        loop reads them."""
        return np.array([self.k, self.d, *self._r0_operator], dtype=np.float64)


@njit
def box_force(k: float, d: float, rx: float, ry: float, rz: float, yaw: float,
              hx: float, hy: float, hz: float, vhx: float, vhy: float, vhz: float,
              ex: float, ey: float, ez: float, vex: float, vey: float,
              vez: float) -> tuple[float, float, float]:
    """:meth:`BoxCoupling.force` on floats: ``K (p_h - p_ee - R(yaw) r0) + D (v_h - v_ee)``
    [N] with the hands ``h``, the gripper ``e`` [m, m/s] and ``r0`` in the operator's
    frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (
        k * (hx - ex - (c * rx - s * ry)) + d * (vhx - vex),
        k * (hy - ey - (s * rx + c * ry)) + d * (vhy - vey),
        k * (hz - ez - rz) + d * (vhz - vez),
    )
