"""Probe geometry: where a fingertip touched, and the footprint that fits the touches.

The gripper probes pointing down with its fingers open around the object: moving
along the closing axis, the finger behind the motion meets the object's near side
with its taxel pad. A touch is a point on the object's outline: the finger's pad
face at the stop, moved across the pad to where the taxels felt it (the pad is
2.4 cm wide, so the touch is at the object's extreme within that strip, not
necessarily on the line through the centre). Felt at the pad's edge, the touch was the
edge meeting a side that slants away from the face (a box met obliquely, or a circle
whose centre lies beyond the strip): a point of the outline, but not the face's support.

A footprint is fitted to the outline points: a circle (centre, radius) or a
rectangle (centre, half sides, yaw), whichever explains them better; a rectangle
needs clearly better residuals to win (a cylinder is the simpler explanation).
Touch points scatter by about half a millimetre (stopping and taxel spread).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import least_squares

from robots.taxels import TaxelParams

BOX_RATIO = 0.6  # a rectangle is chosen when its RMS residual is below this fraction of the circle's
ROUND_RMS_M = 0.0012  # and the circle's is above this (touches scatter by about half a millimetre)


def taxel_offset(grid: np.ndarray, params: TaxelParams | None = None, floor_n: float = 0.06) -> float | None:
    """Where across the pad (along the tool's x axis, m) the finger felt the touch, or None.

    The force-weighted mean column of the taxels above the noise floor, corrected for the
    spreading kernel, which pulls a touch near the pad's edge towards its middle.
    """
    p = params or TaxelParams()
    forces = np.clip(np.asarray(grid, dtype=float) - floor_n, 0.0, None)
    total = float(forces.sum())
    if total <= 1e-9:
        return None
    cols = (np.arange(p.cols) + 0.5) / p.cols * p.width - p.width / 2
    centroid = float((forces.sum(axis=0) * cols).sum() / total)
    true, seen = _centroid_table(p.cols, p.width, p.spread_m)
    return float(np.interp(centroid, seen, true))


def _centroid_table(cols: int, width: float, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """The centroid the taxels report for a touch at each position across the pad."""
    centres = (np.arange(cols) + 0.5) / cols * width - width / 2
    true = np.linspace(-width / 2, width / 2, 97)
    weights = np.exp(-((centres[None, :] - true[:, None]) ** 2) / (2 * spread**2))
    seen = (weights * centres).sum(axis=1) / weights.sum(axis=1)
    return true, seen


@dataclass(frozen=True)
class Touch:
    """One probe touch: a point of the object's outline (x, y) and the probe's direction into it."""

    point: tuple[float, float]
    direction: tuple[float, float]  # unit: the finger moved this way when it met the object
    height: float  # z of the touch (m)
    across: float | None = None  # where across the finger pad the taxels felt it (m), if they could tell
    pad_x: tuple[float, float] | None = None  # unit: the pad's across axis (the tool's x), in the world


@dataclass(frozen=True)
class Support:
    """A side felt with a flat or long pad: the outline's extreme along -normal lies at offset.

    Every outline point p satisfies p . normal >= offset, with equality at the touch.
    """

    normal: tuple[float, float]  # unit, pointing into the object
    offset: float


@dataclass(frozen=True)
class FootprintFit:
    """A footprint fitted to outline points."""

    shape: str  # "cylinder" or "box"
    center: tuple[float, float]
    size: tuple[float, float]  # full extents along its x, y
    yaw: float
    rms: float  # residual (m)
    rms_other: float  # the rejected model's residual (m)


def _rect_distance(points: np.ndarray, cx: float, cy: float, ha: float, hb: float, yaw: float) -> np.ndarray:
    """Signed distance of points to a rectangle's outline (positive outside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = points - (cx, cy)
    x = np.abs(d[:, 0] * c + d[:, 1] * s) - ha
    y = np.abs(-d[:, 0] * s + d[:, 1] * c) - hb
    outside = np.hypot(np.maximum(x, 0.0), np.maximum(y, 0.0))
    inside = np.minimum(np.maximum(x, y), 0.0)
    return outside + inside


SPAN_MARGIN_M = 0.02  # a rectangle's side may exceed the touches' widest spread by this much
OUTLIER_M = 0.004  # a touch this far off the fitted outline is dropped (up to two of them)
# A start converges in 10-60 evaluations; one still going at 100 is a rectangle whose sides run
# free along touches on two facing sides (the span check drops it), and scipy's default of 500
# spent most of the fit's time on those.
MAX_EVALUATIONS = 100
# A touch the taxels place this near the pad's edge (or beyond: they clamp there) was the pad's
# edge meeting the object, not its face: the face, tilted to the side it met, may cut into the
# object beyond the edge, so the touch is a point of the outline but no support. Three_objects
# seed 40 (no side probe): a square box met 26 deg off its faces left eight of nine touches on
# the pads' edges, their faces' supports fitted no rectangle, and it was taken for a 7.4 cm
# cylinder, then grasped by two corners and dropped.
PAD_EDGE_M = 0.001
# A touch read this far or further across the pad lies at its edge: it may lie beyond.
EDGE_ACROSS_M = TaxelParams().width / 2 - PAD_EDGE_M


def fit_footprint(
    touches: list[Touch], center_guess: tuple[float, float], supports: list[Support] | None = None
) -> FootprintFit | None:
    """The circle or rectangle that best explains the touches and supports (three or more in all).

    A touch far off the fitted outline (a finger that met something else) is dropped and
    the fit repeated, while five or more touches remain. Localization asks again of the
    same touches before each turn of the fingers: the answer is remembered.
    """
    guess = (float(center_guess[0]), float(center_guess[1]))
    return _fit_footprint(tuple(touches), guess, tuple(supports or ()))


@lru_cache(maxsize=256)
def _fit_footprint(
    touches: tuple[Touch, ...], center_guess: tuple[float, float], supports: tuple[Support, ...]
) -> FootprintFit | None:
    kept = list(touches)
    fit, other = _fit(kept, center_guess, supports)
    for _ in range(2):
        if fit is None or len(kept) < 5:
            break
        # An outlier for both shapes: a touch far off the circle may be a box's face (seed 31's
        # square box lost the touches that told it from a circle, and was grasped by two corners).
        pts = np.array([t.point for t in kept])
        off = _outline_distance(fit, pts)
        if other is not None:
            off = np.minimum(off, _outline_distance(other, pts))
        worst = int(np.argmax(off))
        if off[worst] <= OUTLIER_M:
            break
        kept.pop(worst)
        fit, other = _fit(kept, center_guess, supports)
    return fit


def _rms(residuals: np.ndarray) -> float:
    return float(np.sqrt(np.mean(residuals**2)))


def _outline_distance(fit: FootprintFit, pts: np.ndarray) -> np.ndarray:
    if fit.shape == "cylinder":
        return np.abs(np.hypot(pts[:, 0] - fit.center[0], pts[:, 1] - fit.center[1]) - fit.size[0] / 2)
    return np.abs(
        _rect_distance(pts, fit.center[0], fit.center[1], fit.size[0] / 2, fit.size[1] / 2, fit.yaw)
    )


_NO_EDGES = (np.zeros((0, 2)), np.zeros((0, 2)))


def _inside_edges(centre: np.ndarray, edges: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """How far a centre stands inside each pad edge that met the outline, less the edge's
    tolerance (positive: within that pad's strip)."""
    at, out = edges
    return np.einsum("ij,ij->i", at - centre, out) - PAD_EDGE_M


def circle_residuals(
    x: np.ndarray,
    pts: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    edges: tuple[np.ndarray, np.ndarray] = _NO_EDGES,
) -> np.ndarray:
    """A circle (cx, cy, r): the points' distances off it, then how far each support misses it,
    then how far its centre stands inside each pad edge that met it (`edges`: the touches at a
    pad's edge and the unit direction out of the pad there): a circle whose centre lies across
    the pad within its width meets the pad's face, not its edge."""
    on = np.hypot(pts[:, 0] - x[0], pts[:, 1] - x[1]) - x[2]
    side = normals @ x[:2] - abs(x[2]) - offsets
    inside = np.maximum(_inside_edges(x[:2], edges), 0.0)
    return np.concatenate([on, side, inside])


def circle_jacobian(
    x: np.ndarray,
    pts: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    edges: tuple[np.ndarray, np.ndarray] = _NO_EDGES,
) -> np.ndarray:
    """d circle_residuals / dx, in closed form (numerical differences cost six times the work)."""
    n, m = len(pts), len(normals)
    d = pts - x[:2]
    dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    out = edges[1]
    jac = np.zeros((n + m + len(out), 3))
    jac[:n, 0], jac[:n, 1], jac[:n, 2] = -d[:, 0] / dist, -d[:, 1] / dist, -1.0
    jac[n : n + m, :2], jac[n : n + m, 2] = normals, -np.sign(x[2]) if x[2] else -1.0
    jac[n + m :, :2] = np.where((_inside_edges(x[:2], edges) > 0.0)[:, None], -out, 0.0)
    return jac


def rect_residuals(x: np.ndarray, pts: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """A rectangle (cx, cy, a, b, yaw): the points' signed distances off it, then the supports'."""
    return _RectFit(pts, normals, offsets).residuals(x)


def rect_jacobian(x: np.ndarray, pts: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """d rect_residuals / dx, in closed form (piecewise: outside a corner, a side, or inside)."""
    return _RectFit(pts, normals, offsets).jacobian(x)


class _RectFit:
    """`rect_residuals` and `rect_jacobian` of one set of points and supports, sharing their work.

    The least-squares solver asks for the Jacobian at the x whose residuals it has just
    computed, a few dozen times per fit: the points' and the supports' coordinates in the
    rectangle's frame are worked out once per x, as columns of one array, so that each step
    is one numpy operation on all of them (the same products and sums, element by element,
    as `_rect_distance`). A support's residual is the rectangle's least extent along its
    normal, cx n0 + cy n1 - |a| |along| - |b| |across|, less its offset.
    """

    def __init__(self, pts: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> None:
        self._n = len(pts)
        self._pts = pts
        self._normals = normals
        self._offsets = offsets
        # Rows: the points relative to the centre (filled in per x), then the supports' normals.
        self._rows = np.vstack([pts, normals])
        self._key: bytes | None = None

    def _at(self, x: np.ndarray) -> None:
        key = x.tobytes()
        if key == self._key:
            return
        self._key = key
        n, rows = self._n, self._rows
        cx, cy, a, b, yaw = x
        c, s = math.cos(yaw), math.sin(yaw)
        rows[:n] = self._pts - (cx, cy)
        # (u, v) = (r0 c + r1 s, -r0 s + r1 c): for the points their coordinates, for the
        # supports their normal's components along and across the rectangle.
        terms = rows[:, :, None] * np.array([[c, -s], [s, c]])
        self._uv = uv = terms[:, 0] + terms[:, 1]
        self._abs_uv = np.abs(uv)
        self._signs = np.sign(uv)
        self._half = half = (abs(a), abs(b))
        self._sides = (1.0 if a >= 0 else -1.0), (1.0 if b >= 0 else -1.0)
        self._cs, self._center = (c, s), (cx, cy)
        self._xy = xy = self._abs_uv[:n] - half  # X = |u| - |a|, Y = |v| - |b|
        self._beyond = beyond = np.maximum(xy, 0.0)
        self._corner = np.hypot(beyond[:, 0], beyond[:, 1])  # distance outside the rectangle

    def residuals(self, x: np.ndarray) -> np.ndarray:
        self._at(x)
        n = self._n
        res = np.empty(len(self._rows))
        np.add(self._corner, np.minimum(self._xy.max(axis=1), 0.0), out=res[:n])
        centre = self._normals * self._center
        extent = self._abs_uv[n:] * self._half
        res[n:] = centre[:, 0] + centre[:, 1] - extent[:, 0] - extent[:, 1] - self._offsets
        return res

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        self._at(x)
        n, (a, b), (sa, sb), (c, s) = self._n, self._half, self._sides, self._cs
        uv, signs = self._uv, self._signs
        # d(X, Y) by (cx, cy, a, b, yaw), per point: rows (n, 2 for X and Y, 5)
        d = np.empty((n, 2, 5))
        d[:, :, 0] = signs[:n] * (-c, s)
        d[:, :, 1] = signs[:n] * (-s, -c)
        d[:, :, 2:4] = ((-sa, 0.0), (0.0, -sb))
        d[:, :, 4] = signs[:n] * uv[:n, ::-1] * (1.0, -1.0)  # (su v, -sv u)
        jac = np.empty((len(self._rows), 5))
        xy, corner = self._xy, self._corner
        jac[:n] = np.where((xy[:, 0] >= xy[:, 1])[:, None], d[:, 0], d[:, 1])  # inside: the nearer side
        weighted = self._beyond[:, :, None] * d  # outside: (X+ dX + Y+ dY) / the corner distance
        np.divide(weighted[:, 0] + weighted[:, 1], corner[:, None], out=jac[:n], where=corner[:, None] > 0.0)
        side = jac[n:]
        side[:, :2] = self._normals
        side[:, 2:4] = self._abs_uv[n:] * (-sa, -sb)
        turn = signs[n:] * (-a, b) * uv[n:, ::-1]
        side[:, 4] = turn[:, 0] + turn[:, 1]
        return jac


def _at_pad_edge(touch: Touch) -> bool:
    return touch.across is not None and abs(touch.across) >= EDGE_ACROSS_M


def _pad_edges(touches: Sequence[Touch]) -> tuple[np.ndarray, np.ndarray]:
    """The touches at a pad's edge whose pad axis is known, and the direction out of the pad
    there: (k, 2) points and (k, 2) unit directions."""
    edge = [t for t in touches if _at_pad_edge(t) and t.pad_x is not None]
    if not edge:
        return _NO_EDGES
    at = np.array([t.point for t in edge], dtype=float)
    out = np.array([np.sign(t.across) * np.asarray(t.pad_x) for t in edge], dtype=float)
    return at, out


def _fit(
    touches: list[Touch], center_guess: tuple[float, float], supports: Sequence[Support] = ()
) -> tuple[FootprintFit | None, FootprintFit | None]:
    """One circle-or-rectangle fit of all the touches and supports: the chosen shape and the other.

    A finger pad's face is flat and square to its motion: where it stopped on something
    inside the pad, the whole outline lies beyond it (a support), which tells a box's corner
    from a circle's side.
    """
    if len(touches) + len(supports) < 3 or len(touches) < 2:
        return None, None
    faces = [
        Support(t.direction, float(np.dot(t.point, t.direction)))
        for t in touches
        if any(t.direction) and not _at_pad_edge(t)
    ]
    n_given = len(supports)
    supports = [*supports, *faces]
    pts = np.array([t.point for t in touches], dtype=float)
    normals = np.array([s.normal for s in supports], dtype=float).reshape(-1, 2)
    offsets = np.array([s.offset for s in supports], dtype=float)
    guess = np.asarray(center_guess, dtype=float)

    data = (pts, normals, offsets, _pad_edges(touches))
    r0 = float(np.mean(np.linalg.norm(pts - guess, axis=1)))
    circ = least_squares(
        circle_residuals,
        (*guess, r0),
        jac=circle_jacobian,
        args=data,
        loss="soft_l1",
        f_scale=0.003,
        max_nfev=MAX_EVALUATIONS,
    )
    res_c = circle_residuals(circ.x, *data)
    rms_c = _rms(res_c)

    # Touches on two facing sides alone leave a rectangle free to grow along them: no side may
    # reach much beyond the touches' spread (the probes went all round the object).
    span = float(np.max(np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)))
    best = None
    rect = _RectFit(pts, normals, offsets)
    for yaw0 in np.linspace(0.0, math.pi / 2, 7, endpoint=False):
        c, s = math.cos(yaw0), math.sin(yaw0)
        rel = pts - guess
        ha0 = float(np.max(np.abs(rel @ (c, s))))
        hb0 = float(np.max(np.abs(rel @ (-s, c))))
        sol = least_squares(
            rect.residuals,
            (*guess, ha0, hb0, yaw0),
            jac=rect.jacobian,
            loss="soft_l1",
            f_scale=0.003,
            max_nfev=MAX_EVALUATIONS,
        )
        rms = _rms(rect.residuals(sol.x))
        if 2 * max(abs(sol.x[2]), abs(sol.x[3])) > span + SPAN_MARGIN_M:
            continue
        if best is None or rms < best[0]:
            best = (rms, sol.x)
    rms_b, xb = best if best is not None else (math.inf, None)
    d = 2 * abs(float(circ.x[2]))
    cylinder = FootprintFit("cylinder", (float(circ.x[0]), float(circ.x[1])), (d, d), 0.0, rms_c, rms_b)
    if xb is None:
        return cylinder, None
    ha, hb, yaw = abs(xb[2]), abs(xb[3]), math.remainder(xb[4], math.pi)
    if ha < hb:  # the footprint's x is its longer side
        ha, hb, yaw = hb, ha, math.remainder(yaw + math.pi / 2, math.pi)
    box = FootprintFit("box", (float(xb[0]), float(xb[1])), (2 * ha, 2 * hb), yaw, rms_b, rms_c)
    # The shape is the fingers' call: their pads and faces place a side to a millimetre, the
    # arm's soft pads (the supports given) to several. With those in, a square box 24 deg off
    # every closing direction fitted a rectangle only 0.63 times the circle's residual, and
    # was taken for a cylinder; by the fingers' touches alone, 0.51.
    keep = np.ones(len(pts) + len(normals), dtype=bool)
    keep[len(pts) : len(pts) + n_given] = False
    fingers_b = _rms(rect.residuals(xb)[keep])
    # The circle's own: its centre inside the pad edges that met it counts against it too.
    fingers_c = _rms(np.concatenate([res_c[: len(keep)][keep], res_c[len(keep) :]]))
    if fingers_b < BOX_RATIO * fingers_c and fingers_c > ROUND_RMS_M and len(touches) >= 4:
        return box, cylinder
    return cylinder, box
