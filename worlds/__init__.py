"""What the robot acts IN: scenario schema, scene builder, objects, the judge."""

import robots  # noqa: F401  (imported first: it silences PyBullet's banner before anyone imports pybullet)
