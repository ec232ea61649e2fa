"""Probing guards: the finger pads' and the wrist's checks that stop a probe gently.

The skin's pads and a plain wrench limit stop the arm on a firm touch (`skills.guards`);
a probe also needs to stop on a light touch that the finger taxels barely feel, held or
passing, and on a finger held back where it has no taxels.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from robots.robot import Guard
from robots.snapshot import Snapshot


def window_load(grid: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Per finger, the largest force over any 3 x 3 block of taxels, above their rest (N).

    A touch spreads over a few neighbouring taxels, the noise over all 78 of them: a block
    sum keeps most of a touch and a ninth of the noise's spread, so it tells a light touch
    from noise far better than the pad's total.
    """
    excess = np.asarray(grid, dtype=float) - rest
    fingers, rows, cols = excess.shape
    padded = np.zeros((fingers, rows + 2, cols + 2))  # np.pad's zeros, without its dispatch
    padded[:, 1:-1, 1:-1] = excess
    blocks = np.zeros_like(excess)
    for dr in range(3):
        for dc in range(3):
            blocks += padded[:, dr : dr + rows, dc : dc + cols]
    return blocks.reshape(fingers, -1).max(axis=1)


SETTLED_FRAMES = 8  # taxel frames (100 Hz) averaged for the light-touch check
SETTLED_SHARE = 0.5  # of the probing limit, on that average


def with_taxels(guard: Guard | None, rest: np.ndarray, limit_n: float) -> Guard:
    """Add a finger-pad check to a guard: the strongest 3 x 3 block of taxels over the limit,
    in two taxel frames running.

    `rest` is the pads' reading untouched, best the mean of several (a single reading's
    noise would add to the touch's). Or over half the limit on the mean of the last eight
    frames: a light tall bottle (0.1 kg, 25 cm) pushed 20 cm up tips at 0.14 N, below the
    limit, and then rolls ahead of the finger without ever pressing harder; averaging cuts
    the taxels' noise by almost three, so that half the limit is as far above it.
    """
    rest = np.asarray(rest, dtype=float)
    frames: deque[np.ndarray] = deque(maxlen=SETTLED_FRAMES)
    over: deque[tuple[str, ...]] = deque([(), ()], maxlen=2)  # sides over the limit, last two frames

    def check(snap: Snapshot) -> str | None:
        # The finger pads first: a touch they feel is also in the wrist's wrench a moment later.
        load = window_load(snap.taxels, rest)
        new = not frames or frames[-1] is not snap.taxels  # a new frame (each is a new array)
        hit = tuple(side for side, f in zip(("left", "right"), load, strict=True) if f > limit_n)
        if new:  # a frame seen again reads the same against the same rest
            over.append(hit)
        # Over the limit in two frames running: the noise alone crosses it in one frame in
        # 7,500 (a slide over nothing a false side every 75 s of probing; seed 18's centre went
        # 12 cm off on one), in two running in none of 500,000; a real touch presses on harder.
        held = [side for side in over[-1] if side in over[-2]]
        if held:
            return f"taxels {'+'.join(held)} ({load.max():.2f} N)"
        if new:
            frames.append(snap.taxels)
        if len(frames) == SETTLED_FRAMES:
            mean = window_load(np.mean(frames, axis=0), rest)
            light = [
                side for side, f in zip(("left", "right"), mean, strict=True) if f > SETTLED_SHARE * limit_n
            ]
            if light:
                return f"taxels {'+'.join(light)} ({mean.max():.2f} N held)"
        return guard(snap) if guard is not None else None

    return check


PUSH_FRAMES = 8  # control periods of wrench averaged for the held-back check
PUSH_N = 1.0  # ... over this, across the tool: 5 sigma of that mean's noise (1 N per sample)


def with_push(guard: Guard | None, way: np.ndarray) -> Guard:
    """Add a held-back check to a guard: the wrist's force across the tool (in the plane normal
    to its axis, the table's plane for a tool pointing down), averaged over the last
    PUSH_FRAMES control periods, over PUSH_N. `way`: the motion (a unit vector in the sensor
    frame), to say whether the tool was held back or pushed aside.

    A finger's outer face has no taxels: sliding on, it pushed a 20 cm box over with 1.2 N
    (seed 149), far below the wrench guard's 5 N; the mean of eight periods is quiet enough
    (0.18 N) to stop at 1 N. Nor has a finger's side edge: sliding past a box's corner, it
    pushed the box aside at 1.3 N, square to the motion, and tipped it. The wrench reads zero
    untouched (the tool's weight compensated): a single reading as the rest would add its
    noise (0.5 N) to every check.
    """
    frames: deque[np.ndarray] = deque(maxlen=PUSH_FRAMES)

    def check(snap: Snapshot) -> str | None:
        frames.append(-np.asarray(snap.wrench[:2], dtype=float))
        if len(frames) == PUSH_FRAMES:
            mean = np.mean(frames, axis=0)
            force = float(np.linalg.norm(mean))
            if force > PUSH_N:
                back = float(mean @ way[:2]) >= 0.5 * force
                return f"{'held back' if back else 'pushed aside'} ({force:.2f} N)"
        return guard(snap) if guard is not None else None

    return check
