"""What the robot DOES: trees composed from skills, success criteria, trial running."""

import robots  # noqa: F401  (imported first: it silences PyBullet's banner before anyone imports pybullet)
