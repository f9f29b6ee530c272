"""Perlin-noise driver for the hand (paper section 4.1).

Keypoint velocities, spaced ``keypoint_dt`` apart, are drawn uniformly from each
actuator's velocity range and interpolated with a Catmull-Rom spline, so velocity is
smooth (C1) in time. The velocity is integrated into each position actuator's target
and the target is clamped to the actuator's control range. The driver owns its random
generator so the hand's motion never depends on what the camera agent does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def catmull_rom(p0: Any, p1: Any, p2: Any, p3: Any, f: Any) -> Any:
    """Catmull-Rom interpolation between p1 (f = 0) and p2 (f = 1).

    Arithmetic only, so it serves numpy arrays (:class:`PerlinDriver`) and torch tensors
    (the batched driver of :mod:`looking.env.warp_backend`) alike.
    """
    f2, f3 = f * f, f * f * f
    return 0.5 * (2 * p1 + (-p0 + p2) * f + (2 * p0 - 5 * p1 + 4 * p2 - p3) * f2 + (-p0 + 3 * p1 - 3 * p2 + p3) * f3)


class PerlinDriver:
    """Smooth random position targets for a set of position actuators.

    Args:
        ctrl_range: (A, 2) control range of each actuator (its position range).
        speed: velocity range in actuator ranges per second; keypoint velocities are
            U[-speed, speed] * (ctrl_max - ctrl_min).
        keypoint_dt: seconds between keypoints.
        duration: seconds of motion to prepare at each reset (the episode length).
    """

    def __init__(self, ctrl_range: np.ndarray, speed: float, keypoint_dt: float, duration: float) -> None:
        self.ctrl_range = np.asarray(ctrl_range, dtype=float)
        self.vmax = speed * (self.ctrl_range[:, 1] - self.ctrl_range[:, 0])
        self.keypoint_dt = keypoint_dt
        # Keypoints k = -1 .. K+1 so that every time in [0, duration] has 4 neighbours.
        self.num_keypoints = int(math.ceil(duration / keypoint_dt)) + 3
        self.keypoints = np.zeros((self.num_keypoints, len(self.vmax)))
        self.target = np.zeros(len(self.vmax))
        self.time = 0.0

    def reset(self, rng: np.random.Generator, initial_target: np.ndarray) -> np.ndarray:
        """Draw a new velocity curve and start from ``initial_target``; returns the target."""
        u = rng.uniform(-1.0, 1.0, size=self.keypoints.shape)
        self.keypoints = u * self.vmax
        self.target = np.clip(np.asarray(initial_target, dtype=float), self.ctrl_range[:, 0], self.ctrl_range[:, 1])
        self.time = 0.0
        return self.target.copy()

    def velocity(self, t: float) -> np.ndarray:
        """Spline-interpolated velocity at time ``t`` seconds after reset; (A,)."""
        s = t / self.keypoint_dt
        i = min(int(math.floor(s)), self.num_keypoints - 4)
        f = s - i
        # keypoints[j + 1] is keypoint time j; the segment [i, i+1] uses i-1 .. i+2.
        p0, p1, p2, p3 = (self.keypoints[min(max(i + j, 0), self.num_keypoints - 1)] for j in range(4))
        return catmull_rom(p0, p1, p2, p3, f)

    def step(self, dt: float) -> np.ndarray:
        """Advance by ``dt`` seconds (midpoint rule) and return the new targets; (A,)."""
        v = self.velocity(self.time + 0.5 * dt)
        self.target = np.clip(self.target + v * dt, self.ctrl_range[:, 0], self.ctrl_range[:, 1])
        self.time += dt
        return self.target.copy()
