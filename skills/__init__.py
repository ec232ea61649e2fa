"""What the robot CAN DO: py_trees behaviours and the algorithms behind them."""

import robots  # noqa: F401  (imported first: it silences PyBullet's banner before anyone imports pybullet)
