"""The python-fcl collision model: workcell, self-collision, clearance, agreement with PyBullet."""

from __future__ import annotations

import itertools

import fcl
import numpy as np
import pybullet as pb
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from robots.kinematics import tool_pose
from robots.model import ARM_JOINTS, HOME, LOWER_LIMIT, UPPER_LIMIT
from robots.urdf import URDF_PATH
from skills.motion.collision import MAX_GRIPPER_WIDTH, CollisionModel, boxes_apart, excluded_self_pairs
from skills.motion.obstacles import (
    BoxObstacle,
    bin_obstacles,
    default_workcell,
    hypothesis_obstacle,
    table_obstacle,
)


@pytest.fixture(scope="module")
def workcell() -> CollisionModel:
    return CollisionModel(default_workcell())


def test_home_is_valid_in_the_default_workcell(workcell: CollisionModel) -> None:
    assert workcell.is_valid(HOME)
    assert workcell.first_collision(HOME) is None


def test_forearm_through_the_table_is_invalid(workcell: CollisionModel) -> None:
    q = np.array(HOME)
    q[1] = -0.2  # shoulder lift: the stretched arm points down through the table top
    assert not workcell.is_valid(q)
    assert workcell.first_collision(q) == "forearm_link - table"


def test_box_around_the_tcp_is_invalid() -> None:
    model = CollisionModel(default_workcell())
    tcp = tool_pose(np.array(HOME))[:3, 3]
    model.add_obstacle(BoxObstacle("probe", tuple(tcp), (0.2, 0.2, 0.05)))
    assert not model.is_valid(HOME)
    assert model.first_collision(HOME).endswith(" - probe")
    model.remove_obstacle("probe")
    assert model.is_valid(HOME)
    with pytest.raises(KeyError, match="probe"):
        model.remove_obstacle("probe")


def test_folded_elbow_is_a_self_collision() -> None:
    free = CollisionModel()  # no obstacles: only the robot itself
    q = np.array(HOME)
    q[2] = -3.0
    pair = free.first_collision(q)
    assert pair is not None and "obstacle" not in pair
    assert pair == "shoulder_link - wrist_1_link"


def test_clearance_inflates_against_obstacles() -> None:
    tcp = tool_pose(np.array(HOME))[:3, 3]
    # a box whose top is 2 cm below the fingertips (their lower ends are at the TCP minus half a pad)
    below = BoxObstacle("below", (tcp[0], tcp[1], tcp[2] - 0.026 - 0.02 - 0.05), (0.2, 0.2, 0.1))
    model = CollisionModel([below])
    assert model.is_valid(HOME)
    model.clearance = 0.03
    assert model.first_collision(HOME) is not None and model.first_collision(HOME).endswith("below")
    model.clearance = 0.01
    assert model.is_valid(HOME)
    with pytest.raises(ValueError, match="clearance"):
        model.clearance = -1.0


def test_gripper_width_moves_the_fingers() -> None:
    tcp = tool_pose(np.array(HOME))[:3, 3]
    # a thin post between the fingertips: free when open, hit when closed
    post = BoxObstacle("post", tuple(tcp), (0.02, 0.02, 0.02))
    model = CollisionModel([post])
    assert model.is_valid(HOME, gripper_width=MAX_GRIPPER_WIDTH)
    assert not model.is_valid(HOME, gripper_width=0.0)


def test_base_pose_moves_the_robot() -> None:
    q = np.array(HOME)
    slab = table_obstacle(height=0.0)
    assert CollisionModel([slab], base_z=0.0).is_valid(q)
    assert not CollisionModel([slab], base_z=-0.45).is_valid(q)  # sunk into the table
    base = np.eye(4)
    base[:3, 3] = (0.0, 0.0, -0.45)
    assert not CollisionModel([slab], base_pose=base).is_valid(q)
    with pytest.raises(ValueError):
        CollisionModel(base_pose=base, base_z=0.0)


def test_batched_check_agrees_with_single_checks(workcell: CollisionModel) -> None:
    rng = np.random.default_rng(3)
    qs = rng.uniform(LOWER_LIMIT, UPPER_LIMIT, (300, 6))
    singles = [workcell.first_collision(q) for q in qs]
    first = next(k for k, pair in enumerate(singles) if pair is not None)
    assert workcell.first_invalid(qs) == (first, singles[first])
    free = [q for q, pair in zip(qs, singles, strict=True) if pair is None]
    assert workcell.first_invalid(np.array(free)) is None


def _box_pose(rotvec: np.ndarray, centre: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    pose[:3, 3] = centre
    return pose


_floats = st.floats(-1.0, 1.0, allow_nan=False)
_vec = st.tuples(_floats, _floats, _floats).map(np.array)
_half = st.tuples(*[st.floats(0.005, 0.3)] * 3).map(np.array)


_same_every_run = settings(max_examples=400, deadline=None, derandomize=True, database=None)


@_same_every_run
@given(_vec, _vec, _vec, _half, _half, st.floats(0.0, 3.0))
def test_boxes_called_apart_never_touch(rot_a, rot_b, offset, half_a, half_b, scale) -> None:
    """The narrowphase's prefilter may only drop pairs that fcl finds apart."""
    pose_a, pose_b = _box_pose(rot_a * 3, np.zeros(3)), _box_pose(rot_b * 3, offset * scale * 0.4)
    apart = boxes_apart(pose_a[None], pose_b[None], half_a[None], half_b[None])[0]
    objects = [
        fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(p[:3, :3], p[:3, 3]))
        for p, h in ((pose_a, half_a), (pose_b, half_b))
    ]
    assert not (apart and fcl.collide(*objects, fcl.CollisionRequest(), fcl.CollisionResult()))


@_same_every_run
@given(_vec, _half, _half)
def test_aligned_boxes_are_apart_exactly_when_a_side_gap_is(offset, half_a, half_b) -> None:
    """What the prefilter keeps is close: for boxes on the same axes, any gap over 1 um shows."""
    pose_a, pose_b = np.eye(4), np.eye(4)
    pose_b[:3, 3] = offset
    pose_b[:3, :3] = np.diag([1.0, -1.0, -1.0])  # turned half a turn: the same box
    gap = float(np.max(np.abs(offset) - half_a - half_b))
    apart = boxes_apart(pose_a[None], pose_b[None], half_a[None], half_b[None])[0]
    assert apart == (gap > 1e-6) or abs(gap - 1e-6) < 1e-8


def test_the_prefilter_changes_no_answer() -> None:
    """With and without dropping the pairs whose boxes are apart, every check answers alike."""
    rng = np.random.default_rng(11)
    obstacles = [*default_workcell(), BoxObstacle("can", (0.6, 0.1, 0.1), (0.07, 0.07, 0.2), 0.3)]
    for clearance in (0.0, 0.01):
        model, reference = CollisionModel(obstacles, clearance), CollisionModel(obstacles, clearance)
        reference._drop_apart = lambda poses, near: None  # type: ignore[method-assign]
        qs = rng.uniform(LOWER_LIMIT, UPPER_LIMIT, (3000, 6))
        widths = rng.uniform(0.0, MAX_GRIPPER_WIDTH, len(qs))
        answers = [  # each configuration alone, as a batch of one (the pass runs on batches)
            (model.first_invalid(q[None], w), reference.first_invalid(q[None], w))
            for q, w in zip(qs, widths, strict=True)
        ]
        assert all(a == b for a, b in answers)
        assert 0.2 < np.mean([a is None for a, _ in answers]) < 0.8  # both kinds were asked
        for k in range(200):  # dense segments, as path checks ask them
            segment = qs[k] + np.linspace(0.0, 1.0, 60)[:, None] * rng.normal(0.0, 0.3, 6)
            assert model.first_invalid(segment, 0.08) == reference.first_invalid(segment, 0.08)


def test_excluded_pairs_are_explained() -> None:
    rules = excluded_self_pairs()
    assert set(rules.values()) <= {
        "adjacent links",
        "tool parts",
        "by construction",
        "cannot touch",
        "touching at most random configurations",
    }
    assert rules[("forearm_link", "upper_arm_link")] == "adjacent links"
    assert rules[("forearm_link", "pad_5")] == "adjacent links"  # a pad wraps its link
    # links three joints apart are always checked
    assert ("shoulder_link", "wrist_1_link") not in rules
    assert ("forearm_link", "gripper_body") not in rules


def test_obstacle_helpers() -> None:
    table = table_obstacle((0.45, 0.0), (1.2, 0.9), 0.02)
    assert table.center[2] + table.size[2] / 2 == pytest.approx(0.02)
    parts = bin_obstacles((-0.1, 0.8), (0.4, 0.3, 0.15), 0.01, 0.0)
    assert len(parts) == 5
    lo = np.min([np.subtract(p.center, np.divide(p.size, 2)) for p in parts], axis=0)
    hi = np.max([np.add(p.center, np.divide(p.size, 2)) for p in parts], axis=0)
    assert np.allclose(lo, (-0.3, 0.65, 0.0)) and np.allclose(hi, (0.1, 0.95, 0.15))
    hyp = hypothesis_obstacle("cup", (0.6, 0.1), (0.06, 0.06), 0.3, 0.12, margin=0.02, floor_z=0.0)
    assert hyp.size == pytest.approx((0.1, 0.1, 0.14)) and hyp.center[2] == pytest.approx(0.07)
    with pytest.raises(ValueError):
        BoxObstacle("flat", (0, 0, 0), (0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match="two obstacles"):
        CollisionModel([table, table])


# --- agreement with PyBullet on the generated URDF ----------------------------------------


def _pybullet_world(
    obstacles: list[BoxObstacle],
) -> tuple[BulletClient, int, dict[str, int], dict[str, int], list[int]]:
    client = BulletClient(pb.DIRECT)
    robot = client.loadURDF(str(URDF_PATH), useFixedBase=True)
    joints, links = {}, {client.getBodyInfo(robot)[0].decode(): -1}
    for index in range(client.getNumJoints(robot)):
        info = client.getJointInfo(robot, index)
        joints[info[1].decode()] = index
        links[info[12].decode()] = index
    bodies = []
    for o in obstacles:
        shape = client.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in o.size])
        orientation = client.getQuaternionFromEuler((0, 0, o.yaw))
        bodies.append(client.createMultiBody(0, shape, basePosition=o.center, baseOrientation=orientation))
    return client, robot, joints, links, bodies


def test_agrees_with_pybullet_away_from_contact() -> None:
    obstacles = [
        *default_workcell(),
        BoxObstacle("wall", (0.55, 0.0, 0.25), (0.05, 0.6, 0.5), yaw=0.4),
        hypothesis_obstacle("cup", (0.7, -0.2), (0.08, 0.08), 0.3, 0.15),
    ]
    model = CollisionModel(obstacles)
    client, robot, joints, links, bodies = _pybullet_world(obstacles)
    self_pairs = sorted(
        {
            tuple(sorted((a, b)))
            for a, b in itertools.combinations(set(model.part_names), 2)
            if tuple(sorted((a, b))) not in model.excluded_pairs
        }
    )
    moving = sorted(set(model.part_names) - {"base_link"})
    rng = np.random.default_rng(11)
    band = 0.005
    disagreements, checked, valid_count = [], 0, 0
    for _ in range(200):
        q = rng.uniform(LOWER_LIMIT, UPPER_LIMIT)
        width = float(rng.uniform(0.0, MAX_GRIPPER_WIDTH))
        for k, name in enumerate(ARM_JOINTS):
            client.resetJointState(robot, joints[name], q[k])
        for name in ("left_finger_joint", "right_finger_joint"):
            client.resetJointState(robot, joints[name], width / 2)
        distances = [
            p[8]
            for link in moving
            for body in bodies
            for p in client.getClosestPoints(robot, body, band + 0.01, linkIndexA=links[link])
        ]
        distances += [
            p[8]
            for a, b in self_pairs
            for p in client.getClosestPoints(
                robot, robot, band + 0.01, linkIndexA=links[a], linkIndexB=links[b]
            )
        ]
        closest = min(distances, default=np.inf)
        valid = model.is_valid(q, width)
        checked += 1
        valid_count += valid
        if (valid and closest < -band) or (not valid and closest > band):
            disagreements.append(
                (q.round(3).tolist(), width, valid, closest, model.first_collision(q, width))
            )
    client.disconnect()
    assert checked == 200 and 30 <= valid_count <= 170  # both answers well represented
    assert disagreements == []
