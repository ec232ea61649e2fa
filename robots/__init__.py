"""What the robot IS: arm, gripper, pads, taxels, F/T, their models and sensor physics."""

from robots.quiet import quiet_stdout

with quiet_stdout():  # PyBullet announces its build time on stdout when first imported
    import pybullet  # noqa: F401
