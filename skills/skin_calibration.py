"""Skin calibration: per-pad baselines and contact thresholds that follow drift.

Seed 001's recipe: average a short window of samples at rest, add a fixed
margin, and keep re-estimating while nothing touches the pad, because an air
chamber's pressure rises as it warms up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CalibrationParams:
    samples: int = 10  # distinct pad samples averaged at rest
    margin_pa: float = 2.5  # threshold above baseline (0.25 N at the default 10 Pa/N)
    noise_factor: float = 4.0  # the margin is at least this many measured noise stds
    adapt_tau_s: float = 2.0  # time constant of baseline tracking while untouched


@dataclass
class SkinCalibration:
    """Baselines and thresholds per pad; `update` with every new sample."""

    baseline: np.ndarray
    margin: np.ndarray
    params: CalibrationParams = field(default_factory=CalibrationParams)
    _last_time: float | None = None
    _last_pressure: np.ndarray | None = None

    @classmethod
    def from_samples(cls, samples: np.ndarray, params: CalibrationParams | None = None) -> SkinCalibration:
        """Baseline = window mean; margin = the larger of the fixed margin and k noise stds."""
        params = params or CalibrationParams()
        samples = np.asarray(samples, dtype=float)
        noise = samples.std(axis=0, ddof=1) if len(samples) > 1 else np.zeros(samples.shape[1])
        margin = np.maximum(params.margin_pa, params.noise_factor * noise)
        return cls(samples.mean(axis=0), margin, params)

    @property
    def threshold(self) -> np.ndarray:
        return self.baseline + self.margin

    def touched(self, pressure: np.ndarray) -> np.ndarray:
        """Indices of the pads whose pressure is over their threshold."""
        return np.flatnonzero(np.asarray(pressure) > self.threshold)

    def excess(self, pressure: np.ndarray) -> np.ndarray:
        """Pressure above baseline (Pa): how hard each pad is pressed."""
        return np.asarray(pressure) - self.baseline

    def update(self, time: float, pressure: np.ndarray) -> None:
        """Track drift with new samples of untouched pads; contacts freeze their pad's baseline."""
        pressure = np.asarray(pressure, dtype=float)
        if self._last_pressure is not None and np.array_equal(pressure, self._last_pressure):
            return  # the same 25 Hz sample read again at a faster tick
        if self._last_time is not None:
            dt = max(time - self._last_time, 0.0)
            alpha = dt / (self.params.adapt_tau_s + dt)
            free = pressure < self.threshold
            self.baseline = np.where(free, self.baseline + alpha * (pressure - self.baseline), self.baseline)
        self._last_time, self._last_pressure = time, pressure.copy()
