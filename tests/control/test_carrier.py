"""CollaborativeCarrier: the composed step, its safety stops, and a simulated Kairos carrying."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from obstaware.control import (
    UR16E_Q_DEF,
    AdmittanceConfig,
    CarrierConfig,
    CollaborativeCarrier,
    KairosKinematics,
)

DT = 0.002
Q_DEF = np.array([0.0, 0.0, 0.0, *UR16E_Q_DEF])
PLAIN = CarrierConfig(admittance=AdmittanceConfig(deadband=0.0, cutoff_hz=None))


def simulate(
    carrier: CollaborativeCarrier,
    force_of: object,
    hand_of: object,
    seconds: float,
    q0: np.ndarray = Q_DEF,
) -> tuple[np.ndarray, list]:
    """An ideal velocity-controlled Kairos: q <- q + qdot dt."""
    q = q0.copy()
    cmds = []
    for k in range(round(seconds / DT)):
        t = k * DT
        cmd = carrier.step(force_of(t, q), hand_of(t, q), q, t)  # type: ignore[operator]
        assert not cmd.stop, cmd.reason
        cmds.append(cmd)
        q = q + cmd.qdot * DT
    return q, cmds


def test_a_force_pushing_the_box_moves_the_base_and_the_arm_stays_near_q_def() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    push = np.array([20.0, 0.0, 0.0])
    q, cmds = simulate(
        carrier, lambda t, q: push if t < 3.0 else np.zeros(3), lambda t, q: None, 4.0
    )
    v_ss = 20.0 / 150.0  # F / D
    # the lag of M / D at the start comes back as the tail after the release
    assert math.isclose(q[0], v_ss * 3.0, rel_tol=0.02)
    assert abs(q[1]) < 0.005 and abs(q[2]) < 0.005
    assert max(np.abs(c.arm_qdot).max() for c in cmds[1000:1500]) < 0.02  # base does the walking
    assert np.abs(q[3:] - Q_DEF[3:]).max() < 0.02
    assert max(np.abs(c.arm_qdot).max() for c in cmds) < 0.5
    assert all(c.alpha == 0.0 and not c.hand_used for c in cmds)  # no hand: admittance only
    mid = cmds[1000]
    np.testing.assert_allclose(mid.v_d, mid.v_adm)
    np.testing.assert_allclose(mid.base_twist_world, mid.qdot[:3])
    assert math.isclose(mid.base_twist_body[0], v_ss, rel_tol=0.02)
    # the end effector tracks the integrated reference
    T = KairosKinematics().fk(q)
    assert np.linalg.norm(T[:3, 3] - cmds[-1].T_d[:3, 3]) < 0.005


def test_rigid_box_walked_by_the_operator_the_base_follows() -> None:
    # Note: for a rigid object every alpha is a fixed point of Eq. 3 in closed loop (the
    # robot moving with the hand leaves no force to explain); the estimator itself is
    # tested on synthetic signals in test_blending.py. Here: the robot follows.
    carrier = CollaborativeCarrier(config=PLAIN)
    kin = carrier.kinematics
    p0 = kin.fk(Q_DEF)[:3, 3]

    def hand_pos(t: float) -> np.ndarray:  # the operator walks forward at 0.25 m/s after 0.5 s
        return p0 + np.array([0.25 * max(t - 0.5, 0.0), 0.0, 0.0])

    def hand_vel(t: float, q: np.ndarray) -> np.ndarray:
        return np.array([0.25 if t > 0.5 else 0.0, 0.0, 0.0])

    def force(t: float, q: np.ndarray) -> np.ndarray:  # a rigid box: a stiff spring
        return 4000.0 * (hand_pos(t) - kin.fk(q)[:3, 3])

    q, cmds = simulate(carrier, force, hand_vel, 4.0)
    assert abs(q[0] - 0.25 * 3.5) < 0.02  # the base followed the operator
    assert np.linalg.norm(kin.fk(q)[:3, 3] - hand_pos(4.0)) < 0.02
    assert np.abs(q[3:] - Q_DEF[3:]).max() < 0.05
    assert all(0.0 <= c.alpha <= 1.0 for c in cmds)


def test_deformable_object_the_hand_velocity_drives_the_robot() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    q, cmds = simulate(
        carrier, lambda t, q: np.zeros(3), lambda t, q: np.array([0.2, 0.0, 0.0]), 2.0
    )
    assert min(c.alpha for c in cmds[300:]) > 0.9
    assert abs(q[0] - 0.2 * 2.0) < 0.05


def test_lost_hand_runs_on_the_admittance_alone() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    q = Q_DEF.copy()
    for k in range(200):
        cmd = carrier.step([10.0, 0.0, 0.0], [0.2, 0.0, 0.0], q, k * DT)
    assert cmd.hand_used
    cmd = carrier.step([10.0, 0.0, 0.0], None, q, 200 * DT)
    assert not cmd.stop and not cmd.hand_used and cmd.alpha == 0.0
    np.testing.assert_allclose(cmd.v_d, cmd.v_adm)
    # a stale hand sample counts as lost too
    cmd = carrier.step([10.0, 0.0, 0.0], [0.2, 0.0, 0.0], q, 201 * DT, hand_stamp=0.0)
    assert not cmd.stop and not cmd.hand_used and cmd.alpha == 0.0


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"force_stamp": 0.0}, "force is stale"),
        ({"q_stamp": 0.0}, "q is stale"),
        ({"force_stamp": 10.0}, "force is stale"),  # from the future: a clock problem
    ],
)
def test_stale_inputs_stop_with_a_reason(kwargs: dict, reason: str) -> None:
    carrier = CollaborativeCarrier()
    carrier.step([0.0, 0.0, 0.0], None, Q_DEF, 0.9)
    cmd = carrier.step([30.0, 0.0, 0.0], None, Q_DEF, 1.0, **kwargs)
    assert cmd.stop and reason in cmd.reason
    np.testing.assert_array_equal(cmd.qdot, 0.0)
    np.testing.assert_array_equal(cmd.base_twist_body, 0.0)
    np.testing.assert_array_equal(cmd.arm_qdot, 0.0)


@pytest.mark.parametrize(
    ("force", "hand", "q", "stamp", "reason"),
    [
        ([math.nan, 0.0, 0.0], None, Q_DEF, 1.0, "force_world"),
        ([0.0, 0.0], None, Q_DEF, 1.0, "force_world"),
        ([0.0, 0.0, 0.0], [0.0, math.inf, 0.0], Q_DEF, 1.0, "v_hand_world"),
        ([0.0, 0.0, 0.0], None, np.r_[Q_DEF[:8], math.nan], 1.0, "q is not"),
        ([0.0, 0.0, 0.0], None, Q_DEF[:6], 1.0, "q is not"),
        ([0.0, 0.0, 0.0], None, "abc", 1.0, "q is not"),
        ([0.0, 0.0, 0.0], None, Q_DEF, math.nan, "stamp"),
        ([0.0, 0.0, 0.0], None, Q_DEF, 0.5, "backwards"),
        ([0.0, 0.0, 0.0], None, Q_DEF, 5.0, "since the previous step"),
        ([0.0, 0.0, 0.0], None, Q_DEF, "soon", "internal error"),
    ],
)
def test_invalid_inputs_stop_with_a_reason(
    force: object, hand: object, q: object, stamp: object, reason: str
) -> None:
    carrier = CollaborativeCarrier()
    carrier.step([0.0, 0.0, 0.0], None, Q_DEF, 0.99)
    cmd = carrier.step(force, hand, q, stamp)  # type: ignore[arg-type]
    assert cmd.stop and reason in cmd.reason
    np.testing.assert_array_equal(cmd.qdot, 0.0)


@settings(max_examples=60)
@given(
    st.one_of(
        st.none(),
        st.floats(allow_nan=True),
        st.text(max_size=3),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=10),
    ),
    st.one_of(st.none(), st.lists(st.floats(allow_nan=True), max_size=4)),
)
def test_step_never_raises(junk: object, hand: object) -> None:
    carrier = CollaborativeCarrier()
    for args in (
        (junk, hand, Q_DEF, 0.0),
        ([0.0, 0.0, 0.0], hand, junk, 0.001),
        (junk, junk, junk, junk),
    ):
        cmd = carrier.step(*args)  # type: ignore[arg-type]
        assert isinstance(cmd.stop, bool)
        assert np.all(np.isfinite(cmd.qdot))


def test_after_a_stop_the_reference_re_anchors_at_the_measured_pose() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    kin = carrier.kinematics
    q = Q_DEF.copy()
    for k in range(500):  # push: the reference runs ahead of q (q is not integrated here)
        cmd = carrier.step([30.0, 0.0, 0.0], None, q, k * DT)
    assert np.linalg.norm(cmd.T_d[:3, 3] - kin.fk(q)[:3, 3]) > 0.05
    assert carrier.step([30.0, 0.0, 0.0], None, q, 500 * DT, force_stamp=0.0).stop
    q2 = q + np.r_[0.3, -0.1, 0.2, np.zeros(6)]  # the robot moved meanwhile
    cmd = carrier.step([0.0, 0.0, 0.0], None, q2, 501 * DT)
    assert not cmd.stop
    np.testing.assert_allclose(cmd.T_d, kin.fk(q2), atol=1e-12)
    np.testing.assert_array_equal(cmd.v_adm, 0.0)
    assert np.abs(cmd.base_twist_world).max() < 1e-6  # no chase of the old reference


def test_reset_with_q_anchors_now() -> None:
    carrier = CollaborativeCarrier()
    q = Q_DEF + np.r_[1.0, 2.0, 0.5, np.zeros(6)]
    carrier.reset(q)
    np.testing.assert_allclose(carrier.reference.T_d, carrier.kinematics.fk(q))


def test_reference_is_kept_within_the_leash_of_the_measured_pose() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    q = Q_DEF.copy()
    p = carrier.kinematics.fk(q)[:3, 3]
    for k in range(3000):  # 6 s of 45 N while the robot does not move (q fixed)
        cmd = carrier.step([45.0, 0.0, 0.0], None, q, k * DT)
    assert np.linalg.norm(cmd.T_d[:3, 3] - p) <= carrier.config.max_position_error + 1e-12


def test_body_twist_is_the_world_twist_seen_from_the_base() -> None:
    carrier = CollaborativeCarrier(config=PLAIN)
    q = Q_DEF.copy()
    q[2] = math.pi / 2  # base facing world +y
    for k in range(300):
        cmd = carrier.step([20.0, 0.0, 0.0], None, q, k * DT)  # push along world +x
    assert cmd.base_twist_world[0] > 0.05
    assert cmd.base_twist_body[1] < -0.05  # = to the robot's right
    assert abs(cmd.base_twist_body[0]) < 0.2 * abs(cmd.base_twist_body[1])


def test_command_serialises_to_json() -> None:
    cmd = CollaborativeCarrier().step([1.0, 2.0, 3.0], None, Q_DEF, 0.0)
    data = json.loads(json.dumps(cmd.to_dict()))
    assert len(data["qdot"]) == 9 and data["stop"] is False and len(data["T_d"]) == 4


def test_the_carrying_demo_example_runs_and_passes(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "carrying_demo.py"
    spec = importlib.util.spec_from_file_location("carrying_demo", path)
    assert spec is not None and spec.loader is not None
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    assert demo.main(["--seconds", "1.0"]) == 0
    assert "OK: the base carried the motion" in capsys.readouterr().out


def test_a_non_finite_hand_sample_stops_even_when_too_old_to_use() -> None:
    carrier = CollaborativeCarrier()
    q = np.array([0.0, 0.0, 0.0, *UR16E_Q_DEF])
    assert not carrier.step([10.0, 0, 0], [0.1, 0, 0], q, 0.0).stop
    old = carrier.step([10.0, 0, 0], [0.1, 0, 0], q, 0.002, hand_stamp=-5.0)
    assert not old.stop and not old.hand_used  # too old: admittance only
    bad = carrier.step([10.0, 0, 0], [math.nan, 0, 0], q, 0.004, hand_stamp=-5.0)
    assert bad.stop and "v_hand_world" in bad.reason
