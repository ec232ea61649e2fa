"""Builds a scenario's world in a PyBullet client: table, bin and seeded objects.

The objects' true poses live in `PlacedObject`s that only the judge (and a
future self-supervised labeller) reads; the robot is given the workcell only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from worlds.scenario import Scenario, sample

REACH_MIN, REACH_MAX = 0.35, 1.15  # objects must stand where the arm's pads and gripper can get them
PLACEMENT_TRIES = 2000
TABLE_EDGE_MARGIN_M = 0.01  # an object overhanging the edge falls at the lightest touch


class PlacementError(ValueError):
    """The objects do not fit the region with the required spacing."""


@dataclass
class PlacedObject:
    """Ground truth of one object: for the judge's eyes only."""

    name: str
    body: int
    shape: str
    footprint: tuple[float, float]  # full extent in its own x, y (m); cylinders: diameter, diameter
    height: float
    mass: float
    break_force_n: float | None
    initial_position: tuple[float, float, float]
    initial_yaw: float


@dataclass
class World:
    client: BulletClient
    scenario: Scenario
    table: int
    bin: int
    objects: list[PlacedObject]

    @property
    def table_height(self) -> float:
        return self.scenario.world.table.height


ROLLING_FRICTION_M = 0.001
"""Rolling resistance of the objects (m: resisting torque per newton pressing). Without it a
can left rocking on its rim rolls round on the rim and gains energy until it falls (the
"Euler's disk" artefact): seed 10's 25 cm can, touched to a 3 deg tilt, fell 7 s later with
nothing near it. 1 mm is 3 % of what tips a 6 cm wide can, and damps the rim rolling."""


SLEEP_THRESHOLD = 0.001
"""Speed (m/s, rad/s) below which a resting object may fall asleep, after Bullet's 2 s. A
sleeping object is tested against nothing that sleeps or stands still (the table), which doubles
the physics' speed (bench/sim_speed.py's bare physics: 35x to 72x CPU); anything that touches it wakes it.
Bullet's own threshold, 0.8 m/s, could freeze a slowly tipping object; at 1 mm/s anything that
visibly moves stays awake."""


def object_body(
    client: BulletClient, mass: float, col: int, vis: int, position, orientation=(0, 0, 0, 1)
) -> int:
    """A free object: a rigid body, not a one-link multibody (the physics runs 30 % faster:
    35x to 46x CPU by bench/sim_speed.py's baseline), that sleeps when at rest."""
    body = client.createMultiBody(
        mass, col, vis, basePosition=position, baseOrientation=orientation, useMaximalCoordinates=True
    )
    sleep_when_still(client, body)
    return body


def sleep_when_still(client: BulletClient, body: int) -> None:
    client.changeDynamics(
        body, -1, activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING, sleepThreshold=SLEEP_THRESHOLD
    )


def configure_physics(client: BulletClient, physics_hz: int, solver_iterations: int) -> None:
    client.resetSimulation()
    client.setGravity(0, 0, -9.81)
    client.setPhysicsEngineParameter(fixedTimeStep=1.0 / physics_hz, numSolverIterations=solver_iterations)


def _box(
    client: BulletClient, half: tuple[float, float, float], pos, rgba, mass: float = 0.0, yaw: float = 0.0
):
    col = client.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
    vis = client.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
    orn = client.getQuaternionFromEuler((0, 0, yaw))
    if mass > 0:
        return object_body(client, mass, col, vis, pos, orn)
    return client.createMultiBody(mass, col, vis, basePosition=pos, baseOrientation=orn)


def _build_table(client: BulletClient, scenario: Scenario) -> int:
    t = scenario.world.table
    thick = 0.05
    body = _box(
        client,
        (t.size[0] / 2, t.size[1] / 2, thick / 2),
        (t.center[0], t.center[1], t.height - thick / 2),
        (0.55, 0.42, 0.3, 1.0),
    )
    client.changeDynamics(body, -1, lateralFriction=t.friction)
    return body


def _build_bin(client: BulletClient, scenario: Scenario) -> int:
    b = scenario.world.bin
    (x, y), (sx, sy, sz), w = b.position, b.size, b.wall
    z0 = scenario.world.table.height
    parts = [
        ((sx / 2, sy / 2, w / 2), (0, 0, w / 2)),
        ((w / 2, sy / 2, sz / 2), (sx / 2 - w / 2, 0, sz / 2)),
        ((w / 2, sy / 2, sz / 2), (-sx / 2 + w / 2, 0, sz / 2)),
        ((sx / 2, w / 2, sz / 2), (0, sy / 2 - w / 2, sz / 2)),
        ((sx / 2, w / 2, sz / 2), (0, -sy / 2 + w / 2, sz / 2)),
    ]
    cols = [client.createCollisionShape(pb.GEOM_BOX, halfExtents=h) for h, _ in parts]
    vis = [
        client.createVisualShape(pb.GEOM_BOX, halfExtents=h, rgbaColor=(0.2, 0.5, 0.3, 1)) for h, _ in parts
    ]
    return client.createMultiBody(
        0,
        cols[0],
        vis[0],
        basePosition=(x, y, z0),
        linkMasses=[0] * 4,
        linkCollisionShapeIndices=cols[1:],
        linkVisualShapeIndices=vis[1:],
        linkPositions=[p for _, p in parts[1:]],
        linkOrientations=[(0, 0, 0, 1)] * 4,
        linkInertialFramePositions=[(0, 0, 0)] * 4,
        linkInertialFrameOrientations=[(0, 0, 0, 1)] * 4,
        linkParentIndices=[0] * 4,
        linkJointTypes=[pb.JOINT_FIXED] * 4,
        linkJointAxis=[(0, 0, 1)] * 4,
    )


def _on_table(scenario: Scenario, p: np.ndarray, r: float) -> bool:
    """Whether a footprint of bounding radius r at p stands wholly on the top (1 cm in)."""
    t = scenario.world.table
    half = np.asarray(t.size) / 2 - TABLE_EDGE_MARGIN_M - r
    return bool(np.all(np.abs(p - np.asarray(t.center)) <= half))


def _sample_positions(scenario: Scenario, radii: list[float], rng: np.random.Generator) -> list[np.ndarray]:
    """Rejection-sample positions in the region: spaced, reachable, each footprint on the table."""
    region = scenario.world.region
    spacing = scenario.world.min_spacing
    placed: list[np.ndarray] = []
    for r in radii:
        for _ in range(PLACEMENT_TRIES):
            p = np.array([rng.uniform(*region.x), rng.uniform(*region.y)])
            reach = float(np.hypot(*p))
            if not REACH_MIN + r <= reach <= REACH_MAX - r or not _on_table(scenario, p, r):
                continue
            if all(np.linalg.norm(p - q) >= spacing for q in placed):
                placed.append(p)
                break
        else:
            raise PlacementError(
                f"{scenario.name}: could not place {len(radii)} objects {spacing} m apart in the region"
            )
    return placed


def _spawn(client: BulletClient, spec, index: int, rng: np.random.Generator, base_z: float):
    """Create one object body; returns (body, footprint, height, mass, yaw)."""
    mass = sample(spec.mass, rng) if spec.mass is not None else None
    friction = sample(spec.friction, rng)
    yaw = math.radians(sample(spec.yaw_deg, rng))
    colour = tuple(spec.color) if spec.color else (*tuple(rng.uniform(0.2, 0.9, 3)), 1.0)
    if spec.shape == "cylinder":
        radius, height = sample(spec.radius, rng), sample(spec.height, rng)
        col = client.createCollisionShape(pb.GEOM_CYLINDER, radius=radius, height=height)
        vis = client.createVisualShape(pb.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=colour)
        body = object_body(client, mass, col, vis, (0, 0, base_z + height / 2))
        footprint = (2 * radius, 2 * radius)
    elif spec.shape == "box":
        size = tuple(sample(v, rng) for v in spec.size)
        body = _box(client, tuple(s / 2 for s in size), (0, 0, base_z + size[2] / 2), colour, mass)
        footprint, height = (size[0], size[1]), size[2]
    else:
        scale = sample(spec.scale, rng)
        body = client.loadURDF(str(spec.path), (0, 0, 0), globalScaling=scale, useMaximalCoordinates=True)
        sleep_when_still(client, body)
        if mass is not None:
            client.changeDynamics(body, -1, mass=mass)
        lo, hi = client.getAABB(body, -1)
        footprint, height = (hi[0] - lo[0], hi[1] - lo[1]), hi[2] - lo[2]
        client.resetBasePositionAndOrientation(body, (0, 0, base_z - lo[2] + 0.001), (0, 0, 0, 1))
    if mass is None:
        mass = client.getDynamicsInfo(body, -1)[0]
    client.changeDynamics(
        body,
        -1,
        lateralFriction=friction,
        spinningFriction=0.005,
        rollingFriction=ROLLING_FRICTION_M,
        frictionAnchor=1,
    )
    return body, footprint, height, mass, yaw


def build_world(client: BulletClient, scenario: Scenario, rng: np.random.Generator) -> World:
    """Reset the client and lay out the scenario's world, objects placed by the seed."""
    configure_physics(client, scenario.sim.physics_hz, scenario.sim.solver_iterations)
    table = _build_table(client, scenario)
    bin_body = _build_bin(client, scenario)
    z0 = scenario.world.table.height
    spawned = [(spec, i, *_spawn(client, spec, i, rng, z0)) for i, spec in enumerate(scenario.world.objects)]
    radii = [0.5 * math.hypot(*fp) for _, _, _, fp, _, _, _ in spawned]
    positions = _sample_positions(scenario, radii, rng)
    objects = []
    for (spec, i, body, footprint, height, mass, yaw), xy in zip(spawned, positions, strict=True):
        pos, orn = client.getBasePositionAndOrientation(body)
        yaw_orn = client.multiplyTransforms(
            (0, 0, 0), client.getQuaternionFromEuler((0, 0, yaw)), (0, 0, 0), orn
        )[1]
        start = (float(xy[0]), float(xy[1]), pos[2])
        client.resetBasePositionAndOrientation(body, start, yaw_orn)
        fragile = spec.fragile.break_force_n if spec.fragile else None
        objects.append(
            PlacedObject(
                spec.resolved_name(i), body, spec.shape, footprint, height, mass, fragile, start, yaw
            )
        )
    return World(client, scenario, table, bin_body, objects)
