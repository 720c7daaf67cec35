"""A skid-steered base like the iRobot ATRV Jr: true motion with slip, and wheel odometry.

The base turns its left and right wheel pairs at the speeds the kinematic
(differential-drive) model asks for. The ground does not follow exactly: when it turns,
the true yaw rate is a slowly varying fraction ``slip(t)`` of the kinematic one, the body
skids sideways in arcs, and the wheels turn a little more than the ground moves.
Odometry applies the differential-drive model to the *measured* wheel speeds (with
encoder noise and per-wheel radius errors) and a fixed, imperfectly calibrated slip
factor, so it knows nothing of the slip's variation: it drifts, mostly in heading.

Poses ``(x, y, yaw)`` [m, m, rad]; speeds [m/s], yaw rates [rad/s], times [s].
"""

from __future__ import annotations

import math

import numpy as np


def slip_process(n: int, dt: float, mean: float, std: float, tau: float,
                 rng: np.random.Generator) -> np.ndarray:
    """``n`` samples every ``dt`` [s] of an Ornstein-Uhlenbeck slip factor.

    Stationary mean ``mean`` and std ``std``, correlation time ``tau`` [s]; clipped to
    (0.5, 1.0] so that the base always turns, never more than commanded.
    """
    a = np.exp(-dt / tau) if tau > 0 else 0.0
    kick = std * np.sqrt(1.0 - a * a) * rng.standard_normal(n)
    out = np.empty(n)
    s = mean + std * rng.standard_normal()
    for i in range(n):
        s = mean + a * (s - mean) + kick[i]
        out[i] = s
    return np.clip(out, 0.5, 1.0)


def wheel_speeds(v: np.ndarray, w: np.ndarray, track: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wheel surface speeds [m/s] for body speed ``v`` and yaw rate ``w``."""
    return v - 0.5 * track * w, v + 0.5 * track * w


def true_twist(v_left: np.ndarray, v_right: np.ndarray, track: float, slip: np.ndarray,
               forward_slip: float, lateral_skid: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's true motion (forward, lateral [m/s], yaw rate [rad/s]) from wheel speeds.

    Yaw rate is ``slip`` times the kinematic one; forward speed is reduced by
    ``forward_slip``; in an arc the body skids outward at ``lateral_skid * v * w`` [m/s].
    """
    v = 0.5 * (v_left + v_right) * (1.0 - forward_slip)
    w = slip * (v_right - v_left) / track
    return v, -lateral_skid * v * w, w


def odometry_twist(v_left_meas: np.ndarray, v_right_meas: np.ndarray, track: float,
                   odom_slip: float) -> tuple[np.ndarray, np.ndarray]:
    """Odometric forward speed [m/s] and yaw rate [rad/s] from measured wheel speeds.

    The differential-drive model with the calibrated slip factor ``odom_slip`` (the
    effective track of a skid-steer base is ``track / odom_slip``).
    """
    return 0.5 * (v_left_meas + v_right_meas), odom_slip * (v_right_meas - v_left_meas) / track


def integrate_step(pose: tuple[float, float, float], vx: float, vy: float, w: float,
                   dt: float) -> tuple[float, float, float]:
    """One midpoint-rule step of body velocity ``(vx, vy, w)`` over ``dt`` [s]."""
    x, y, th = pose
    mid = th + 0.5 * w * dt
    c, s = math.cos(mid), math.sin(mid)
    return x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, th + w * dt


def integrate_track(start: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Dead reckoning (N+1, 3) of forward speeds ``v`` and yaw rates ``w`` (N,) from ``start``.

    Midpoint rule, vectorised; yaw is unwrapped (continuous).
    """
    yaw = start[2] + np.concatenate([[0.0], np.cumsum(w * dt)])
    mid = yaw[:-1] + 0.5 * w * dt
    x = start[0] + np.concatenate([[0.0], np.cumsum(v * np.cos(mid) * dt)])
    y = start[1] + np.concatenate([[0.0], np.cumsum(v * np.sin(mid) * dt)])
    return np.column_stack([x, y, yaw])


def measured_wheel_speeds(v_left: np.ndarray, v_right: np.ndarray, scale: np.ndarray,
                          noise: float, rng: np.random.Generator
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Encoder readings [m/s]: true wheel speeds times ``scale`` (2,) plus white noise."""
    moving = (np.abs(v_left) + np.abs(v_right)) > 1e-6  # a stopped encoder reads zero
    nl = rng.normal(0.0, noise, v_left.shape) * moving
    nr = rng.normal(0.0, noise, v_right.shape) * moving
    return v_left * scale[0] + nl, v_right * scale[1] + nr


def limit_rate(current: float, target: float, max_step: float) -> float:
    """Move ``current`` toward ``target`` by at most ``max_step`` (acceleration limit)."""
    return current + min(max(target - current, -max_step), max_step)
