"""The top view of an exploring episode: what the robot felt, and what it concluded.

Drawn from the episode record alone (matplotlib, Agg): the table and the region,
the swept area (the coverage grid), every contact point coloured by the cluster it
went to (grey: noise), the hypotheses' footprints (solid), and the true footprints
from the judge (dashed) so a reader sees at once how close the robot got.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon, Rectangle


def _footprint(ax, centre, size, yaw_deg: float, round_: bool, **style) -> None:
    if round_:
        ax.add_patch(Circle(centre, max(size) / 2, **style))
        return
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    half = np.array(size) / 2
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    pts = [
        (centre[0] + c * a * half[0] - s * b * half[1], centre[1] + s * a * half[0] + c * b * half[1])
        for a, b in corners
    ]
    ax.add_patch(Polygon(pts, closed=True, **style))


def _coverage(ax, coverage: dict[str, Any]) -> None:
    bits = np.unpackbits(np.frombuffer(bytes.fromhex(coverage["covered_hex"]), dtype=np.uint8))
    n = coverage["nx"] * coverage["ny"]
    grid = bits[:n].reshape(coverage["nx"], coverage["ny"]).T.astype(float)
    cell = coverage["cell_m"]
    x0, y0 = coverage["x0"] - cell / 2, coverage["y0"] - cell / 2
    extent = (x0, x0 + coverage["nx"] * cell, y0, y0 + coverage["ny"] * cell)
    ax.imshow(
        np.ma.masked_where(grid == 0, grid),
        origin="lower",
        extent=extent,
        cmap="Greens",
        alpha=0.4,
        vmin=0,
        vmax=1.5,
        zorder=1.5,  # above the table, below the contacts
    )


def plot_contacts(record: dict[str, Any], path: str | Path) -> Path:
    """Write the top view of `record` to `path` (PNG) and return the path."""
    fig, ax = plt.subplots(figsize=(8, 8))
    cell = record.get("workcell") or {}
    if cell:
        (cx, cy), (sx, sy) = cell["table_center"], cell["table_size"]
        ax.add_patch(Rectangle((cx - sx / 2, cy - sy / 2), sx, sy, facecolor="#d9c7a8", edgecolor="#8a7350"))
        (rx0, rx1), (ry0, ry1) = cell["region_x"], cell["region_y"]
        ax.add_patch(Rectangle((rx0, ry0), rx1 - rx0, ry1 - ry0, fill=False, ls=":", ec="k", label="region"))
        (bx, by), (bsx, bsy, _) = cell["bin_position"], cell["bin_size"]
        ax.add_patch(
            Rectangle((bx - bsx / 2, by - bsy / 2), bsx, bsy, facecolor="#9fc5a8", edgecolor="#3b7a4b")
        )
        ax.annotate("bin", (bx, by), ha="center", va="center")
    if record.get("coverage"):
        _coverage(ax, record["coverage"])
    contacts = record.get("contacts") or []
    clusters = sorted(
        {c.get("cluster") for c in contacts if c.get("cluster") is not None and c.get("cluster") >= 0}
    )
    colours = {k: plt.cm.tab10(i % 10) for i, k in enumerate(clusters)}
    for c in contacts:
        colour = colours.get(c.get("cluster"), (0.5, 0.5, 0.5, 1.0))
        seg = np.array(c.get("segment") or [c["point"], c["point"]])
        ax.plot(seg[:, 0], seg[:, 1], color=colour, lw=1, alpha=0.5)
        ax.plot(c["point"][0], c["point"][1], "o", ms=4, color=colour)
    for obj in record.get("objects") or []:
        pos = obj.get("initial_position", obj.get("position"))
        _footprint(ax, pos[:2], obj["footprint_m"], obj.get("yaw_deg", 0.0), obj["shape"] == "cylinder",
                   fill=False, ls="--", ec="k", lw=1.2)  # fmt: skip
        ax.annotate(
            obj["name"], (pos[0], pos[1] - max(obj["footprint_m"]) / 2 - 0.02), ha="center", fontsize=8
        )
    for h in record.get("hypotheses") or []:
        _footprint(ax, h["position"], h["size"], h.get("yaw_deg", 0.0), h.get("shape") == "cylinder",
                   fill=False, ec="tab:red", lw=2)  # fmt: skip
        ax.annotate(f"{h['name']} ({h.get('confidence', 0):.2f})", h["position"], color="tab:red", fontsize=8)
    ax.plot([], [], "k--", label="true footprint (judge)")
    ax.plot([], [], color="tab:red", lw=2, label="hypothesis")
    ax.plot([], [], "o", color="tab:blue", label="contact (colour: cluster)")
    ax.plot(0, 0, "k^", ms=10, label="robot base")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{record.get('scenario')} seed {record.get('seed')}: {record.get('outcome')}")
    ax.legend(loc="lower left", fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
