"""A tree visitor that makes episodes explainable: which nodes failed, and why.

The failure reason of an episode is the last leaf that failed before the tree
gave up, with its feedback message; counts per node feed the trial summary.
"""

from __future__ import annotations

from collections import Counter

import py_trees
from py_trees.common import Status


class FailureObserver(py_trees.visitors.VisitorBase):
    def __init__(self) -> None:
        super().__init__(full=False)
        self.counts: Counter[str] = Counter()
        self._last_leaf: tuple[str, str] | None = None

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        if behaviour.status != Status.FAILURE:
            return
        self.counts[behaviour.name] += 1
        # The node that really failed: a leaf, or a decorator that failed its child (a timeout).
        if all(child.status != Status.FAILURE for child in behaviour.children):
            self._last_leaf = (behaviour.name, behaviour.feedback_message)

    @property
    def failures(self) -> dict[str, int]:
        return dict(self.counts)

    def reason(self) -> str | None:
        """'Node Name: feedback' of the last failing leaf, or None."""
        if self._last_leaf is None:
            return None
        name, message = self._last_leaf
        return f"{name}: {message}" if message else name
