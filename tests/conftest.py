"""Shared test set-up."""

import py_trees
import pytest


@pytest.fixture(autouse=True)
def _clean_blackboard():
    """Every test starts and ends with an empty py_trees blackboard (it is process-global)."""
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
