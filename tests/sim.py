"""Small simulated setups the tests share: a table, the robot, and objects to press it with.

Tests may read ground truth to set up and to check; skills never do.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from robots.quiet import quiet_stdout
from robots.robot import Robot, RobotConfig
from skills.sweep_plan import arm_pose
from worlds.scene import object_body

PHYSICS_HZ = 240
STEPS_PER_CONTROL = 4


class Bench:
    """A table at z=0 and the robot, stepped like an episode (guards every control period)."""

    def __init__(self, config: RobotConfig | None = None, q0=None, seed: int = 0) -> None:
        with quiet_stdout():
            self.client = BulletClient(pb.DIRECT)
        c = self.client
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=1.0 / PHYSICS_HZ, numSolverIterations=150)
        half = (0.8, 0.8, 0.025)
        self.table = c.createMultiBody(
            0, c.createCollisionShape(pb.GEOM_BOX, halfExtents=half), basePosition=(0.45, 0, -0.025)
        )
        kwargs = {} if q0 is None else {"q0": tuple(q0)}
        self.robot = Robot(c, config or RobotConfig(), np.random.default_rng(seed), **kwargs)

    def box(self, half, position, mass: float = 0.0, friction: float = 1.0) -> int:
        c = self.client
        shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        if mass > 0:  # free to move: the world's kind of object
            body = object_body(c, mass, shape, -1, position)
        else:
            body = c.createMultiBody(0, shape, basePosition=position)
        c.changeDynamics(body, -1, lateralFriction=friction, spinningFriction=0.005, frictionAnchor=1)
        return body

    def step(self, seconds: float, on_control=None, on_physics=None) -> None:
        """Advance the simulation; `on_control` runs every control period, `on_physics` every step."""
        for _ in range(round(seconds * PHYSICS_HZ / STEPS_PER_CONTROL)):
            self.robot.control_update()
            if on_control is not None:
                on_control(self.robot.sense())
            for _ in range(STEPS_PER_CONTROL):
                self.robot.pre_step()
                self.client.stepSimulation()
                self.robot.post_step()
                if on_physics is not None:
                    on_physics(self.robot.sense())

    def link_position(self, name: str) -> np.ndarray:
        return np.array(self.client.getLinkState(self.robot.id, self.robot.link_index(name))[4])

    def close(self) -> None:
        self.client.disconnect()


def sweep_pose(heading_deg: float = 0.0) -> np.ndarray:
    """The cane pose with the arm pointing along a world heading."""
    return arm_pose(math.radians(heading_deg) + math.pi, 0.09, 0.085)
