"""Kinematics against itself (FK of IK), against PyBullet's link frames, and against
finite differences: the three ways a sign or frame error in the DH algebra shows up."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pybullet_utils.bullet_client import BulletClient

from robots.kinematics import dh_frames, fk, ik, ik_closest, jacobian, tool_pose
from robots.model import ARM_JOINTS, ARM_LINKS, DH_D, LOWER_LIMIT, MAX_VELOCITY, TOOL_OFFSET, UPPER_LIMIT
from robots.urdf import URDF_PATH

LOWER = np.array(LOWER_LIMIT)
UPPER = np.array(UPPER_LIMIT)
POS_TOL = 1e-6  # m
ROT_TOL = 1e-6  # rad


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two rotation matrices, accurate near 0."""
    r = a.T @ b
    sin = 0.5 * math.sqrt((r[2, 1] - r[1, 2]) ** 2 + (r[0, 2] - r[2, 0]) ** 2 + (r[1, 0] - r[0, 1]) ** 2)
    return math.atan2(sin, 0.5 * (np.trace(r) - 1.0))


def assert_pose_close(actual: np.ndarray, expected: np.ndarray) -> None:
    dp = float(np.linalg.norm(actual[:3, 3] - expected[:3, 3]))
    dr = rotation_angle(actual[:3, :3], expected[:3, :3])
    assert dp < POS_TOL and dr < ROT_TOL, f"position off by {dp:.3g} m, rotation by {dr:.3g} rad"


def angle_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Joint-wise distance up to multiples of 2*pi."""
    return np.abs((np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi)


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(LOWER, UPPER, size=(n, 6))


def conditioning(q: np.ndarray) -> float:
    """How far q is from the wrist, elbow and shoulder singularities (0 on one)."""
    flange = fk(q)
    wrist_centre = flange[:3, 3] - DH_D[5] * flange[:3, 2]
    shoulder = (math.hypot(wrist_centre[0], wrist_centre[1]) - DH_D[3]) / DH_D[3]
    return min(abs(math.sin(q[4])), abs(math.sin(q[2])), shoulder)


def well_conditioned(q: np.ndarray) -> bool:
    """Away from the singularities, where branches merge."""
    return conditioning(q) > 0.05


def transform(xyz: tuple[float, float, float], yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:3, :3] = ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    t[:3, 3] = xyz
    return t


# --- inverse kinematics round trips -------------------------------------------------------


def test_fk_of_ik_is_the_pose_on_thousands_of_random_poses() -> None:
    rng = np.random.default_rng(7)
    for q in random_q(rng, 3000):
        target = tool_pose(q)
        solutions = ik(target)
        assert 1 <= len(solutions) <= 8
        assert np.all(solutions >= LOWER) and np.all(solutions <= UPPER)
        for solution in solutions:
            assert_pose_close(tool_pose(solution), target)
        # The configuration the pose came from is one of the branches.
        assert angle_gap(solutions, q).max(axis=1).min() < 1e-6


def test_without_reference_the_angles_are_principal() -> None:
    rng = np.random.default_rng(8)
    for q in random_q(rng, 200):
        solutions = ik(tool_pose(q))
        assert np.all(np.abs(solutions) <= math.pi + 1e-12)


# Special values put the arm exactly on its singularities: stretched or folded elbow
# (q3 = 0, pi), wrist aligned (q5 = 0, pi); hypothesis' tiny floats land next to them.
special = st.sampled_from([0.0, math.pi / 2, -math.pi / 2, math.pi, -math.pi])


def joint(i: int) -> st.SearchStrategy[float]:
    span = st.floats(LOWER_LIMIT[i], UPPER_LIMIT[i], allow_nan=False)
    return st.one_of(span, special) if i in (2, 3, 4) else span


@settings(max_examples=1000, deadline=None)
@given(q=st.tuples(*(joint(i) for i in range(6))), tool=st.sampled_from([0.0, TOOL_OFFSET, 0.35]))
# CI's random draw at 45cb522: elbow stretched, wrist 6e-8 rad from aligned, wrist centre
# 0.03 mm off the shoulder cylinder; the branch through q was lost to rounding.
@example(q=(0.0, 4.609, 0.0, 0.0, 6e-8, 0.0), tool=0.0)
@example(q=(0.0, 4.609, 0.0, 0.0, 2e-9, 0.0), tool=0.35)
def test_ik_with_reference_returns_the_configuration_even_on_singularities(
    q: tuple[float, ...], tool: float
) -> None:
    q_arr = np.array(q)
    target = fk(q_arr, tool)
    solutions = ik(target, q_arr, tool_offset=tool)
    assert len(solutions) >= 1
    for solution in solutions:
        assert_pose_close(fk(solution, tool), target)
    assert np.all(solutions >= LOWER) and np.all(solutions <= UPPER)
    # With q itself as reference, q is a branch. Next to a singularity (elbow stretched or
    # folded, wrist aligned, wrist centre on the shoulder cylinder) joint angles are
    # ill-conditioned: rounding of the pose becomes 1e-8..1e-4 rad there (the pose is
    # still exact, checked above), so q is only recognised as the nearest branch, up to
    # 2*pi where q sits on a joint limit.
    if conditioning(q_arr) > 1e-3:
        assert np.abs(solutions - q_arr).max(axis=1).min() < 1e-7
    else:
        assert angle_gap(solutions, q_arr).max(axis=1).min() < 1e-2


def test_ik_with_a_base_transform() -> None:
    base = transform((0.4, -0.3, 0.72), 0.8)
    rng = np.random.default_rng(9)
    for q in random_q(rng, 100):
        world = tool_pose(q, base)
        solutions = ik(world, q, base=base)
        assert np.abs(solutions[0] - q).max() < 1e-6 or not well_conditioned(q)
        for solution in solutions:
            assert_pose_close(tool_pose(solution, base), world)
        # The same world pose without the base is a different (robot-frame) pose.
        assert not np.allclose(tool_pose(q), world)


def test_wrist_singularity_keeps_the_reference_q6() -> None:
    q = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.9])
    target = tool_pose(q)
    for q6 in (-2.0, 0.0, 1.5):
        q_ref = np.array([0.3, -1.2, 1.4, -0.7, 0.1, q6])
        solutions = ik(target, q_ref)
        # Only the shoulder branch of q is singular; the other sees the flange tilted.
        aligned = np.abs(np.sin(solutions[:, 4])) < 1e-9
        assert aligned.sum() == 2  # elbow up and down
        assert np.allclose(solutions[aligned, 5], q6)
        # Joint 6 turns about the axis of joints 2-4 there: the planar chain takes up q6.
        assert np.allclose(solutions[0, [0, 4, 5]], (0.3, 0.0, q6))
        for solution in solutions:
            assert_pose_close(tool_pose(solution), target)
    solutions = ik(target)
    assert np.allclose(solutions[np.abs(np.sin(solutions[:, 4])) < 1e-9, 5], 0.0)


def test_a_generic_pose_has_eight_distinct_branches() -> None:
    target = tool_pose(np.array([0.4, -1.1, 1.3, -1.8, -1.2, 0.5]))
    solutions = ik(target)
    assert solutions.shape == (8, 6)
    gaps = angle_gap(solutions[:, None, :], solutions[None, :, :]).max(axis=2)
    assert np.all(gaps[~np.eye(8, dtype=bool)] > 1e-3)


# --- unreachable poses ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "position",
    [(2.0, 0.0, 0.3), (0.0, -2.0, 0.0), (1.0, 1.0, 1.2), (0.0, 0.0, 2.5), (0.0, 0.0, -1.5)],
)
def test_unreachable_poses_have_no_solution(position: tuple[float, float, float]) -> None:
    pose = np.eye(4)
    pose[:3, 3] = position
    solutions = ik(pose)
    assert solutions.shape == (0, 6)
    assert ik_closest(pose, np.zeros(6)) is None


def test_a_wrist_centre_inside_the_shoulder_cylinder_is_unreachable() -> None:
    # Tool pointing down, wrist centre 5 cm from the base axis: closer than d4 = 0.174 m.
    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[:3, 3] = (0.05, 0.0, 0.5 - TOOL_OFFSET - DH_D[5])
    assert len(ik(pose)) == 0


# --- choosing among branches -----------------------------------------------------------------


def test_ik_closest_returns_the_reference_configuration() -> None:
    rng = np.random.default_rng(11)
    checked = 0
    for q in random_q(rng, 600):
        if not well_conditioned(q):
            continue
        checked += 1
        best = ik_closest(tool_pose(q), q)
        assert best is not None
        assert np.abs(best - q).max() < 1e-6
    assert checked > 300


def test_branches_are_sorted_by_weighted_distance_to_the_reference() -> None:
    rng = np.random.default_rng(12)
    weights = 1.0 / np.array(MAX_VELOCITY) ** 2
    for q in random_q(rng, 200):
        q_ref = rng.uniform(LOWER, UPPER)
        solutions = ik(tool_pose(q), q_ref)
        cost = (((solutions - q_ref) ** 2) * weights).sum(axis=1)
        assert np.all(np.diff(cost) >= -1e-12)
        # Each joint is the 2*pi-equivalent nearest the reference that the limits allow.
        for j in range(6):
            for value in solutions[:, j]:
                for k in (-1, 1):
                    other = value + 2 * math.pi * k
                    if LOWER[j] <= other <= UPPER[j]:
                        assert abs(value - q_ref[j]) <= abs(other - q_ref[j]) + 1e-9


def test_reference_shifted_by_two_pi_is_followed() -> None:
    q = np.array([0.5, -1.3, 1.2, -1.5, -1.4, 0.7])
    shifted = q + np.array([-2 * math.pi, 0.0, 0.0, 2 * math.pi, 0.0, -2 * math.pi])
    best = ik_closest(tool_pose(q), shifted)
    assert best is not None
    assert np.abs(best - shifted).max() < 1e-6


def test_max_jump_refuses_a_big_joint_change() -> None:
    q = np.array([0.5, -1.3, 1.2, -1.5, -1.4, 0.7])
    near = q + 0.01
    step = ik_closest(tool_pose(q), near, max_jump=0.05)
    assert step is not None and np.abs(step - q).max() < 1e-6
    # The same pose seen from a base turned 0.5 rad away: the nearest branch swings q1.
    swung = q + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert ik_closest(tool_pose(swung), q, max_jump=0.3) is None
    best = ik_closest(tool_pose(swung), q, max_jump=0.6)
    assert best is not None and np.abs(best - swung).max() < 1e-6


# --- forward kinematics against the simulator ----------------------------------------------


@pytest.fixture(scope="module")
def sim() -> BulletClient:
    client = BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


def load_robot(client: BulletClient, base: np.ndarray | None) -> tuple[int, dict[str, int], dict[str, int]]:
    """Load the URDF; return its id and the joint and link indices by name."""
    if base is None:
        body = client.loadURDF(str(URDF_PATH), useFixedBase=True)
    else:
        yaw = math.atan2(base[1, 0], base[0, 0])
        body = client.loadURDF(
            str(URDF_PATH),
            basePosition=base[:3, 3].tolist(),
            baseOrientation=client.getQuaternionFromEuler((0.0, 0.0, yaw)),
            useFixedBase=True,
        )
    joints, links = {}, {}
    for index in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, index)
        joints[info[1].decode()] = index
        links[info[12].decode()] = index
    return body, joints, links


def sim_link_pose(client: BulletClient, body: int, link: int) -> np.ndarray:
    position, orientation = client.getLinkState(body, link, computeForwardKinematics=True)[4:6]
    pose = np.eye(4)
    pose[:3, :3] = np.array(client.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    pose[:3, 3] = position
    return pose


def rot_z(angle: float) -> np.ndarray:
    return transform((0.0, 0.0, 0.0), angle)


@pytest.mark.parametrize("base", [None, transform((0.3, -0.2, 0.75), 2.1)], ids=["origin", "on_table"])
def test_fk_matches_the_simulated_link_frames(sim: BulletClient, base: np.ndarray | None) -> None:
    body, joints, links = load_robot(sim, base)
    rng = np.random.default_rng(13)
    configurations = [np.zeros(6), np.array([math.pi, -1.9, 1.9, -1.571, -1.571, 0.0]), *random_q(rng, 60)]
    for q in configurations:
        for name, angle in zip(ARM_JOINTS, q, strict=True):
            sim.resetJointState(body, joints[name], float(angle))
        frames = dh_frames(q, base)
        for i, name in enumerate(ARM_LINKS):
            # URDF link i is DH frame i turned by its own joint angle.
            assert_pose_close(sim_link_pose(sim, body, links[name]), frames[i] @ rot_z(q[i]))
        assert_pose_close(sim_link_pose(sim, body, links["flange"]), frames[6])
        assert_pose_close(sim_link_pose(sim, body, links["flange"]), fk(q, base=base))
        assert_pose_close(sim_link_pose(sim, body, links["tcp"]), tool_pose(q, base))
    sim.removeBody(body)


def test_dh_frames_end_at_fk() -> None:
    q = np.array([0.2, -0.9, 1.1, 0.4, -0.6, 2.0])
    frames = dh_frames(q)
    assert frames.shape == (7, 4, 4)
    assert np.allclose(frames[0], np.eye(4))
    assert np.allclose(frames[6], fk(q))
    tcp = fk(q, TOOL_OFFSET)
    assert np.allclose(tcp[:3, 3], frames[6][:3, 3] + TOOL_OFFSET * frames[6][:3, 2])
    assert np.allclose(tcp[:3, :3], frames[6][:3, :3])


# --- Jacobian ----------------------------------------------------------------------------------


def rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation vector of a small rotation (the log map; fine away from pi)."""
    angle = rotation_angle(np.eye(3), r)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return axis * (0.5 * angle / math.sin(angle)) if angle > 1e-12 else 0.5 * axis


@pytest.mark.parametrize("tool", [0.0, TOOL_OFFSET])
@pytest.mark.parametrize("base", [None, transform((0.1, 0.2, 0.7), -0.6)], ids=["origin", "on_table"])
def test_jacobian_matches_finite_differences(tool: float, base: np.ndarray | None) -> None:
    rng = np.random.default_rng(14)
    h = 1e-6
    for q in random_q(rng, 20):
        jac = jacobian(q, tool, base)
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            plus, minus = fk(q + dq, tool, base), fk(q - dq, tool, base)
            linear = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
            angular = rotvec(plus[:3, :3] @ minus[:3, :3].T) / (2 * h)
            assert np.allclose(jac[:3, j], linear, atol=1e-7)
            assert np.allclose(jac[3:, j], angular, atol=1e-7)
