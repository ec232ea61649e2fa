"""The verdict every task that touches the table shares: nothing knocked over, nothing pushed far."""

from __future__ import annotations

from typing import Any

MAX_PUSH_M = 0.02  # touching must not push an object further than this


def disturbance(objects: list[dict[str, Any]]) -> str:
    """The failure reason for objects the judge saw toppled or pushed too far; "" if none was."""
    toppled = [o["name"] for o in objects if o["toppled"]]
    if toppled:
        return f"toppled: {', '.join(toppled)}"
    pushed = [o["name"] for o in objects if o["max_moved_m"] > MAX_PUSH_M]
    if pushed:
        return f"pushed more than {MAX_PUSH_M * 100:.0f} cm: {', '.join(pushed)}"
    return ""
