"""Fuzzy segments (SPEC §2): a line fitted to collinear points, with trapezoidal uncertainty.

``FuzzySegments`` holds a set of segments as arrays (struct of arrays), in one frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LASER = 0
SONAR = 1


@dataclass
class FuzzySegments:
    """``n`` fuzzy segments ``FS = (θ, ρ, tρ, tθ, P_i, P_j, k)`` in one frame.

    ``rho`` (n,) [m] ≥ 0 and ``theta`` (n,) [rad]: the line ``x cos θ + y sin θ = ρ``.
    ``t_rho``, ``t_theta`` (n, 4): trapezoids of deviations ``(-v0, -v1, v1, v0)`` [m], [rad].
    ``start``, ``end`` (n, 2) [m]: the endpoints on the line. ``k`` (n,): readings fitted.
    ``source`` (n,): ``LASER`` or ``SONAR``. ``oldest_ns`` (n,): stamp of the oldest reading.
    """

    rho: np.ndarray
    theta: np.ndarray
    t_rho: np.ndarray
    t_theta: np.ndarray
    start: np.ndarray
    end: np.ndarray
    k: np.ndarray
    source: np.ndarray
    oldest_ns: np.ndarray

    @staticmethod
    def empty() -> FuzzySegments:
        z = np.zeros(0)
        return FuzzySegments(z, z.copy(), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 2)),
                             np.zeros((0, 2)), np.zeros(0, dtype=np.int64),
                             np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.rho)

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.end - self.start, axis=1)

    def select(self, mask: np.ndarray) -> FuzzySegments:
        return FuzzySegments(*(getattr(self, f)[mask] for f in _FIELDS))

    @staticmethod
    def concat(parts: list[FuzzySegments]) -> FuzzySegments:
        parts = [p for p in parts if len(p)]
        if not parts:
            return FuzzySegments.empty()
        return FuzzySegments(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))


_FIELDS = ("rho", "theta", "t_rho", "t_theta", "start", "end", "k", "source", "oldest_ns")
