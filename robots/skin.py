"""AIRSKIN pad physics: what a soft air chamber reports when something presses it.

A pad reads the internal air pressure of its chamber (Pa above ambient). The
pressure follows the summed normal contact force on the pad through a
first-order lag, sits on a per-pad baseline that drifts as the pad warms up, is
noisy, and is sampled at the pad electronics' rate (about 25 Hz). The model is
pure numpy so it is tested without a simulator; the robot feeds it forces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SkinParams:
    """Pad signal parameters; every one can be set from the scenario."""

    n_pads: int = 11
    update_hz: float = 25.0
    gain: float = 10.0  # Pa per N of summed normal force
    lag_s: float = 0.02
    noise_std: float = 0.5  # Pa
    drift_per_min: float = 1.0  # Pa per minute, the largest warm-up rate
    baseline: tuple[float, float] = (180.0, 220.0)  # Pa, drawn per pad


RESTING_N = 1e-6
"""A lagged force below this on every pad is let go to zero (it reads 1e-5 Pa, against
0.5 Pa of noise), 0.35 s after a 10 N touch."""


class SkinModel:
    """The pads' chamber dynamics, stepped at the physics rate, sampled at update_hz."""

    def __init__(self, params: SkinParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self.baseline = rng.uniform(*params.baseline, size=params.n_pads)
        # Warm-up: every pad drifts upward at its own rate, up to drift_per_min.
        self.drift_rate = rng.uniform(0.3, 1.0, size=params.n_pads) * params.drift_per_min / 60.0
        self._force = np.zeros(params.n_pads)  # lagged force (N)
        self._resting = True  # no force left in the lag: nothing to decay
        self._time = 0.0
        self._next_sample = 0.0
        self._period = 1.0 / params.update_hz
        self._alpha_dt, self._alpha = None, 1.0
        self.pressure = self._sample()

    def _sample(self) -> np.ndarray:
        p = self.params
        clean = self.baseline + self.drift_rate * self._time + p.gain * self._force
        reading = clean + self._rng.normal(0.0, p.noise_std, size=p.n_pads)
        reading.setflags(write=False)
        return reading

    def step(self, dt: float, contact_force: np.ndarray | None) -> None:
        """Advance by one physics step with the summed normal force per pad (N); None: nothing
        presses any pad (the usual step: a lag that has died away is left alone)."""
        if dt != self._alpha_dt:  # the lag's factor, worked out once for the physics step
            self._alpha_dt = dt
            self._alpha = dt / (self.params.lag_s + dt) if self.params.lag_s > 0 else 1.0
        if contact_force is not None:
            self._force += self._alpha * (contact_force - self._force)
            self._resting = False
        elif not self._resting:
            self._force -= self._alpha * self._force  # the same numbers as a zero force above
            if self._force.max() < RESTING_N:
                self._force[:] = 0.0
                self._resting = True
        self._time += dt
        if self._time + 1e-9 >= self._next_sample:
            self.pressure = self._sample()
            self._next_sample += self._period

    def true_baseline(self) -> np.ndarray:
        """The pads' current rest pressure (for tests of the model only)."""
        return self.baseline + self.drift_rate * self._time
