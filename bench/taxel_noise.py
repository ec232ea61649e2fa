"""How often the finger taxels' noise alone looks like a touch to the probing guard.

A probe stops when a finger pad's strongest 3 x 3 block of taxels, above its rest (the
mean of eight untouched frames), is over the probing limit (`LocalizeParams.taxel_force_n`).
This draws untouched frames from the sensor's own noise model (`robots.taxels`) and
counts, per rule, the frames that would stop a probe over nothing: the block over the
limit in one frame (the baseline, the rule before b5918f1) and in two frames running
(`skills.probe_guards.with_taxels`). Prints the counts, the rate per frame, the probing
time between false touches at the pads' 100 Hz, and the ratio of the two rules' counts;
the last line is machine-readable.

    python bench/taxel_noise.py [--frames 500000] [--seed 1]
"""

from __future__ import annotations

import argparse

import numpy as np

from robots.taxels import TaxelGrid, TaxelParams
from skills.localize.params import LocalizeParams
from skills.probe_guards import window_load

REST_FRAMES = 8  # untouched frames averaged for the rest (the localization keeps eight)
RUN_FRAMES = 250  # frames drawn per rest: a slide of 2.5 s


def false_touches(frames: int, seed: int, limit_n: float) -> tuple[int, int, int]:
    """(frames drawn, frames over the limit, frames over it with the one before)."""
    p = TaxelParams()
    grid = TaxelGrid(p)
    rng = np.random.default_rng(seed)
    shape = (2, p.rows, p.cols)
    drawn = single = double = 0
    while drawn < frames:
        rest = grid.read_untouched(rng, count=2 * REST_FRAMES).reshape(REST_FRAMES, *shape).mean(axis=0)
        run = grid.read_untouched(rng, count=2 * RUN_FRAMES).reshape(RUN_FRAMES, *shape)
        over = np.array([(window_load(frame, rest) > limit_n).any() for frame in run])
        drawn += RUN_FRAMES
        single += int(over.sum())
        double += int((over[1:] & over[:-1]).sum())
    return drawn, single, double


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    limit = LocalizeParams().taxel_force_n
    hz = TaxelParams().update_hz
    drawn, single, double = false_touches(args.frames, args.seed, limit)
    print(f"{drawn} untouched frames, probing limit {limit} N on a 3 x 3 block, rest of {REST_FRAMES} frames")
    for name, count in (("one frame (baseline)", single), ("two frames running", double)):
        if count:
            share = f"1 in {drawn / count:,.0f}; a false touch every {drawn / count / hz:.0f} s of probing"
        else:
            share = f"none of {drawn:,}"
        print(f"  {name:22s} {count:6d} frames over the limit, {share}")
    ratio = f"{single / double:.0f}" if double else "inf"
    print(f"one-frame / two-frame false touches: {ratio}")
    print(f"frames={drawn} one_frame={single} two_frames={double}")


if __name__ == "__main__":
    main()
