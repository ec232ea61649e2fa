"""Fingertip taxel grids: contact forces spread over the pad's sensing cells.

PyBullet splits one physical contact into a few points with an arbitrary
division of the force, so single points are never read one by one: each point's
normal force is spread with a Gaussian kernel onto the cells around it and the
grid sums them, which conserves the total force whatever the split.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TaxelParams:
    rows: int = 13  # along the finger (row 0 nearest the gripper body, the last row at the tip)
    cols: int = 6  # across the finger
    length: float = 0.052  # pad extent along the finger (m)
    width: float = 0.024  # pad extent across (m)
    spread_m: float = 0.003  # kernel std
    noise_std: float = 0.02  # N per taxel
    update_hz: float = 100.0


class TaxelGrid:
    """One finger pad's grid; `read` turns contact points in pad coordinates into forces."""

    def __init__(self, params: TaxelParams) -> None:
        self.params = params
        p = params
        self._row_centres = (np.arange(p.rows) + 0.5) / p.rows * p.length - p.length / 2
        self._col_centres = (np.arange(p.cols) + 0.5) / p.cols * p.width - p.width / 2

    def spread(self, along: np.ndarray, across: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Forces (N) per taxel for contact points at (along, across) metres from the pad centre."""
        p = self.params
        grid = np.zeros((p.rows, p.cols))
        if len(force) == 0:
            return grid
        s2 = 2.0 * p.spread_m**2
        wr = np.exp(-((self._row_centres[None, :] - along[:, None]) ** 2) / s2)  # (n, rows)
        wc = np.exp(-((self._col_centres[None, :] - across[:, None]) ** 2) / s2)  # (n, cols)
        weights = wr[:, :, None] * wc[:, None, :]
        totals = weights.sum(axis=(1, 2))
        inside = totals > 1e-12
        if inside.all():  # the usual case, without the cost of boolean indexing
            weights /= totals[:, None, None]
        else:
            weights[inside] /= totals[inside, None, None]
        return np.einsum("n,nrc->rc", force, weights)

    def read(
        self,
        along: np.ndarray,
        across: np.ndarray,
        force: np.ndarray,
        rng: np.random.Generator,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """The grid as the sensor reports it: spread forces plus noise, never negative.

        `out` (rows, cols), if given, receives the grid (the robot fills both fingers' grids
        into one array).
        """
        p = self.params
        grid = self.spread(along, across, force) + rng.normal(0.0, p.noise_std, size=(p.rows, p.cols))
        # np.clip(grid, 0.0, None) is this maximum, after a few microseconds of dispatch.
        return np.maximum(grid, 0.0, out=out)

    def read_untouched(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """What `read` gives for `count` pads with no contact point, shape (count, rows, cols).

        The same numbers as `count` calls of `read`: the generator keeps nothing between
        draws, so one draw of count grids is those grids in a row; and the noise is added to
        an empty grid of +0.0, which changes no value (a draw around 0.0 is never -0.0).
        """
        p = self.params
        return np.maximum(rng.normal(0.0, p.noise_std, size=(count, p.rows, p.cols)), 0.0)
