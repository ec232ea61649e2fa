"""Where the robot time went: each control period charged to what the robot was doing.

Time per object is the figure clear_table is measured by, and it is spent in a few
hundred motions spread over a dozen skills. The ledger charges the simulated time of
every control period to the leaf that ran it and, for the skills that run a plan of
motions (the sweeps and the localization: `motion_kind`), to the kind of motion too
("Localize: probe", "Sweep: lower"). It reads the tree only: an episode with a ledger
is the episode without one, bit for bit.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import py_trees
from py_trees.common import Status


class TimeLedger(py_trees.visitors.VisitorBase):
    """A tree visitor: robot time per running leaf, and per leaf and motion kind."""

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__(full=False)
        self._clock = clock
        self.by_node: Counter[str] = Counter()
        self.by_motion: Counter[str] = Counter()
        self._running: py_trees.behaviour.Behaviour | None = None
        self._charged: tuple[str, str | None] | None = None  # what ran since `_since`
        self._since = clock()

    def initialise(self) -> None:
        self._running = None

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        if behaviour.status == Status.RUNNING and not behaviour.children:
            self._running = behaviour

    def finalise(self) -> None:
        """After a tick, before the physics runs it: the period just ended goes to what ran in it."""
        self.close()
        leaf = self._running
        self._charged = None if leaf is None else (leaf.name, getattr(leaf, "motion_kind", None))

    def close(self) -> None:
        """Charge the time since the last tick (the episode calls it once more at its end)."""
        now = self._clock()
        if self._charged is not None and now > self._since:
            name, motion = self._charged
            self.by_node[name] += now - self._since
            if motion:
                self.by_motion[f"{name}: {motion}"] += now - self._since
        self._since = now

    def report(self) -> dict[str, dict[str, float]]:
        """Seconds by node and by node and motion, largest first (JSON-ready)."""

        def rounded(counter: Counter[str]) -> dict[str, float]:
            return {k: round(v, 2) for k, v in counter.most_common()}

        return {"by_node": rounded(self.by_node), "by_motion": rounded(self.by_motion)}
