"""On-line measurement-noise variance: sample variance over a sliding window, with a floor.

The paper re-estimates the force-sensor noise variance R_k from the last 50 samples (100 ms at
500 Hz); ≈ 0.6 N² for a static contact, ≈ 100 N² while sliding (docs/design.md §10.7).
"""

from __future__ import annotations

import math

import numpy as np

from wbc.errors import ConfigError, InvalidState

__all__ = ["WindowedVariance"]


class WindowedVariance:
    """Unbiased sample variance (ddof = 1) of the last ``window`` samples, floored at ``floor``.

    Until the window is full ``variance`` returns ``initial``. Running sums of the samples minus an
    anchor are kept in O(1) per sample; the sums are recomputed exactly (and re-anchored) once per
    window so rounding cannot accumulate. Units: samples in [N] give a variance in [N²].
    """

    def __init__(self, window: int = 50, floor: float = 1e-2, initial: float = 0.6) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 2:
            raise ConfigError(f"must be an integer ≥ 2, got {window!r}", field="window")
        if not (math.isfinite(floor) and floor > 0.0):
            raise ConfigError(f"must be a finite variance > 0 [N²], got {floor!r}", field="R_floor")
        if not (math.isfinite(initial) and initial > 0.0):
            raise ConfigError(f"must be a finite variance > 0 [N²], got {initial!r}", field="R0")
        self.window = window
        self.floor = float(floor)
        self.initial = float(initial)
        self._buf: list[float] = [0.0] * window
        self.reset()

    def reset(self) -> None:
        """Empty the window; ``variance`` is ``max(initial, floor)`` again."""
        self._buf = [0.0] * self.window
        self._n = 0
        self._i = 0
        self._anchor = 0.0
        self._s1 = 0.0
        self._s2 = 0.0
        self._since_exact = 0
        self._var = max(self.initial, self.floor)

    @property
    def variance(self) -> float:
        """Return the current estimate [unit²] (floored)."""
        return self._var

    @property
    def full(self) -> bool:
        """Return True once ``window`` samples have been seen."""
        return self._n >= self.window

    def update(self, sample: float) -> float:
        """Add one sample and return the updated variance estimate."""
        x = float(sample)
        if not math.isfinite(x):
            raise InvalidState(f"noise estimator sample must be finite, got {sample!r}")
        if self._n == 0:
            self._anchor = x
        w = self.window
        d = x - self._anchor
        if self._n >= w:
            old = self._buf[self._i] - self._anchor
            self._s1 -= old
            self._s2 -= old * old
        else:
            self._n += 1
        self._buf[self._i] = x
        self._i = (self._i + 1) % w
        self._s1 += d
        self._s2 += d * d
        self._since_exact += 1
        if self._n >= w:
            if self._since_exact >= w:
                buf = np.asarray(self._buf)
                self._anchor = float(np.mean(buf))
                dev = buf - self._anchor
                self._s1 = float(np.sum(dev))
                self._s2 = float(dev @ dev)
                self._since_exact = 0
            var = (self._s2 - self._s1 * self._s1 / w) / (w - 1)
            self._var = max(self.floor, var)
        return self._var
