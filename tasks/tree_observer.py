"""A tree visitor that makes episodes explainable: which nodes failed, and why.

The failure reason of an episode is the last leaf that failed before the tree
gave up, with its feedback message; counts per node feed the trial summary. It
also keeps when each leaf began to run, so that the report can say what the robot
was doing when the judge saw an object fall or break.
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Callable

import py_trees
from py_trees.common import Status


class FailureObserver(py_trees.visitors.VisitorBase):
    def __init__(self, clock: Callable[[], float] | None = None) -> None:
        super().__init__(full=False)
        self.counts: Counter[str] = Counter()
        self._last_leaf: tuple[str, str] | None = None
        self._clock = clock
        self._starts: list[float] = []  # sim time each running leaf began (ascending)
        self._leaves: list[str] = []
        self._running: py_trees.behaviour.Behaviour | None = None

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        if behaviour.status == Status.RUNNING and not behaviour.children and self._clock is not None:
            if behaviour is not self._running:
                self._running = behaviour
                self._starts.append(self._clock())
                self._leaves.append(behaviour.name)
            return
        if behaviour.status != Status.FAILURE:
            return
        self.counts[behaviour.name] += 1
        # The node that really failed: a leaf, or a decorator that failed its child (a timeout).
        if all(child.status != Status.FAILURE for child in behaviour.children):
            self._last_leaf = (behaviour.name, behaviour.feedback_message)

    @property
    def failures(self) -> dict[str, int]:
        return dict(self.counts)

    def doing_at(self, time: float) -> str | None:
        """The leaf that was running at sim time `time` (None before the first, or without a clock)."""
        k = bisect.bisect_right(self._starts, time) - 1
        return self._leaves[k] if k >= 0 else None

    def reason(self) -> str | None:
        """'Node Name: feedback' of the last failing leaf, or None."""
        if self._last_leaf is None:
            return None
        name, message = self._last_leaf
        return f"{name}: {message}" if message else name
