"""Planar geometry: angles, poses ``(x, y, yaw)`` and lines ``x cos θ + y sin θ = ρ``."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wrap", "wrap_angle", "compose", "inverse", "relative", "transform_points",
           "line_from_endpoints", "transform_lines", "point_line_distance",
           "interpolate_track"]


TWO_PI = 2.0 * math.pi


def wrap(a: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) [rad] wrapped into ``[-π, π)``.

    The one definition of angle wrapping: it works on Python floats and numpy arrays, and
    the numba kernels compile this same function (``njit(wrap)``).
    """
    return (a + math.pi) % TWO_PI - math.pi


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angle(s) [rad] wrapped into ``[-π, π)``, as a float array."""
    return wrap(np.asarray(a, dtype=float))


def _pose3(a: object) -> bool:
    """``a`` is one float64 pose (3,): the scalar path of :func:`compose` and friends."""
    return type(a) is np.ndarray and a.shape == (3,) and a.dtype == np.float64


# The scalar path computes each element with the same operations in the same order as the
# array path (numpy's cos / sin on a float run the same loop; float arithmetic and % are
# IEEE double as numpy's): the results are the same to the bit, without the small arrays
# and np.stack of the array path (~15 µs a call; a tracking cycle makes several).
_cos, _sin = np.cos, np.sin


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a ⊕ b``: pose ``b`` (expressed in frame ``a``) in ``a``'s parent frame. (..., 3)."""
    if _pose3(a) and _pose3(b):
        return np.array(_compose3(*a.tolist(), *b.tolist()))
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def _compose3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
              ) -> tuple[float, float, float]:
    c, s = _cos(a2), _sin(a2)
    return a0 + c * b0 - s * b1, a1 + s * b0 + c * b1, wrap(a2 + b2)


def _inverse3(a0: float, a1: float, a2: float) -> tuple[float, float, float]:
    c, s = _cos(a2), _sin(a2)
    return -c * a0 - s * a1, s * a0 - c * a1, wrap(-a2)


def inverse(a: np.ndarray) -> np.ndarray:
    """``⊖a``, so that ``compose(inverse(a), a) = 0``."""
    if _pose3(a):
        return np.array(_inverse3(*a.tolist()))
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``⊖a ⊕ b``: pose ``b`` seen from pose ``a`` (both in the same frame)."""
    if _pose3(a) and _pose3(b):
        return np.array(_compose3(*_inverse3(*a.tolist()), *b.tolist()))
    return compose(inverse(a), b)


def transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (N, 2) given in frame ``pose`` expressed in its parent frame."""
    pose, pts = np.asarray(pose, dtype=float), np.asarray(pts, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([pose[0] + c * pts[..., 0] - s * pts[..., 1],
                     pose[1] + s * pts[..., 0] + c * pts[..., 1]], axis=-1)


def line_from_endpoints(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ρ, θ)`` of the lines through ``p`` and ``q`` (..., 2), with ρ ≥ 0.

    θ is the direction of the normal from the origin to the line; for a line through
    the origin θ is the normal pointing left of ``p → q``.
    """
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    d = q - p
    theta = np.arctan2(d[..., 0], -d[..., 1])  # direction of the left normal (-dy, dx)
    n = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    rho = (p * n).sum(axis=-1)
    flip = rho < 0
    return np.abs(rho), wrap_angle(np.where(flip, theta + np.pi, theta))


def transform_lines(pose: np.ndarray, rho: np.ndarray, theta: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Lines ``(ρ, θ)`` given in frame ``pose`` expressed in its parent frame (ρ ≥ 0)."""
    pose = np.asarray(pose, dtype=float)
    th = np.asarray(theta, dtype=float) + pose[2]
    r = np.asarray(rho, dtype=float) + pose[0] * np.cos(th) + pose[1] * np.sin(th)
    return np.abs(r), wrap_angle(np.where(r < 0, th + np.pi, th))


def point_line_distance(pts: np.ndarray, rho: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Signed distance ``x cos θ + y sin θ − ρ`` of points (..., 2) from lines."""
    pts = np.asarray(pts, dtype=float)
    return pts[..., 0] * np.cos(theta) + pts[..., 1] * np.sin(theta) - rho


def interpolate_track(stamps_ns: np.ndarray, poses: np.ndarray, query_ns: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pose track (stamps [ns] sorted, poses (N, 3)) at the ``query_ns`` stamps.

    Returns ``(poses (Q, 3), travelled (Q,) [m], inside (Q,) bool)``: linear in x and y and
    along the shorter arc in yaw (wrapped to ``[-π, π)``); ``travelled`` is the track's path
    length up to each query; queries outside the track take its first or last pose and
    ``inside`` is False for them.
    """
    t = np.asarray(stamps_ns, dtype=np.int64)
    q = np.asarray(query_ns, dtype=np.int64).reshape(-1)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    tf = (t - t[0]).astype(float)
    qf = (q - t[0]).astype(float)
    yaw = np.unwrap(p[:, 2])  # consecutive differences within π: linear = shorter arc
    out = np.stack([np.interp(qf, tf, p[:, 0]), np.interp(qf, tf, p[:, 1]),
                    wrap_angle(np.interp(qf, tf, yaw))], axis=-1)
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p[:, :2], axis=0).T))])
    return out, np.interp(qf, tf, path), (q >= t[0]) & (q <= t[-1])
