"""Laser mounts from chains of static transforms (base -> mount -> laser), as
robot_state_publisher writes them for a URDF."""

from __future__ import annotations

import math

import pytest

from obstaware.geometry.frames import Pose2D
from obstaware.replay.bag import TransformSample
from obstaware.replay.runner import collect_mount_edges, mount_from_edges


def tf(parent: str, child: str, x: float, y: float, yaw: float, static: bool = True) -> TransformSample:
    return TransformSample(0.0, parent, child, Pose2D(x, y, yaw), static)


def test_a_chain_composes_to_the_lasers_pose_on_the_base() -> None:
    edges: dict = {}
    collect_mount_edges(edges, [
        tf("base_link", "top_plate", 0.1, 0.0, 0.0),
        tf("top_plate", "front_mount", 0.3, 0.2, math.pi / 4),
        tf("front_mount", "front_laser", 0.1, 0.0, math.pi / 4),
    ], "base_link")
    T = mount_from_edges(edges, "base_link", "front_laser")
    assert T is not None
    # by hand: (0.1, 0) + (0.3, 0.2) then 0.1 along the mount's 45 deg axis; yaw 90 deg
    assert T.x == pytest.approx(0.4 + 0.1 * math.cos(math.pi / 4), abs=1e-12)
    assert T.y == pytest.approx(0.2 + 0.1 * math.sin(math.pi / 4), abs=1e-12)
    assert T.yaw == pytest.approx(math.pi / 2, abs=1e-12)
    # the same as composing the 3 x 3 matrices
    M = (Pose2D(0.1, 0, 0).matrix @ Pose2D(0.3, 0.2, math.pi / 4).matrix
         @ Pose2D(0.1, 0, math.pi / 4).matrix)
    assert (T.x, T.y) == pytest.approx((M[0, 2], M[1, 2]), abs=1e-12)


def test_a_direct_transform_is_used_as_it_is() -> None:
    edges: dict = {}
    collect_mount_edges(edges, [tf("base_link", "rear_laser", -0.24, 0.005, math.pi, static=False)],
                        "base_link")
    assert mount_from_edges(edges, "base_link", "rear_laser") == Pose2D(-0.24, 0.005, math.pi)


def test_broken_or_looping_chains_and_dynamic_links_give_no_mount() -> None:
    edges: dict = {}
    collect_mount_edges(edges, [
        tf("base_link", "arm_base", 0.2, 0.0, 0.0),
        tf("arm_base", "wrist", 0.5, 0.0, 1.0, static=False),  # a moving joint: not a mount
        tf("wrist", "wrist_laser", 0.1, 0.0, 0.0),
        tf("a", "b", 0, 0, 0), tf("b", "a", 0, 0, 0),            # a loop
        tf("b", "loop_laser", 0, 0, 0),
    ], "base_link")
    assert mount_from_edges(edges, "base_link", "wrist_laser") is None
    assert mount_from_edges(edges, "base_link", "loop_laser") is None
    assert mount_from_edges(edges, "base_link", "unknown") is None
    assert mount_from_edges(edges, "base_link", "base_link") == Pose2D(0.0, 0.0, 0.0)
