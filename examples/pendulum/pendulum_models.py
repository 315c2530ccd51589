"""A pendulum and a sensor of its bob's horizontal position: models written in Python,
named in pendulum.toml and data.toml as ``pendulum_models:Pendulum`` and
``pendulum_models:Horizontal`` (beliefsim imports this file from the scenario's folder).

The state is the angle from the vertical (rad) and the angular rate (rad/s); the noise
is an angular acceleration (rad/s^2), constant over each step. A step is velocity
Verlet: the angle from the rate and the acceleration, then the rate from the mean of
the accelerations at both ends (second order; Euler's steps would let the swing's
energy grow and the filter, trusting them, would be overconfident). ``f``, ``F_x`` and
``F_w`` take the keyword ``dt``, so a data run's uneven steps each get their own length.
"""

from __future__ import annotations

import math

import numpy as np


class Pendulum:
    state_names = ("theta", "omega")
    input_names = ()
    angular = (True, False)

    def __init__(self, length: float = 1.0, g: float = 9.81, accel_sd: float = 0.1) -> None:
        self.length, self.g = length, g
        self.noise_cov = [[accel_sd**2]]

    def _accel(self, theta):  # type: ignore[no-untyped-def]
        return -self.g / self.length * np.sin(theta)

    def f(self, x, u, w=None, *, dt):  # type: ignore[no-untyped-def]
        theta, omega = x[..., 0], x[..., 1]
        noise = 0.0 if w is None else w[..., 0]
        a = self._accel(theta)
        theta_next = theta + dt * omega + 0.5 * dt * dt * (a + noise)
        omega_next = omega + 0.5 * dt * (a + self._accel(theta_next)) + dt * noise
        return np.stack([theta_next, omega_next], axis=-1)

    def F_x(self, x, u, *, dt):  # type: ignore[no-untyped-def]
        k = self.g / self.length
        c0 = -k * math.cos(x[0])
        c1 = -k * math.cos(float(self.f(x, u, dt=dt)[0]))
        d_th = 1.0 + 0.5 * dt * dt * c0  # d theta_next / d theta
        return np.array([
            [d_th, dt],
            [0.5 * dt * (c0 + c1 * d_th), 1.0 + 0.5 * dt * dt * c1],
        ])  # fmt: skip

    def F_w(self, x, u, *, dt):  # type: ignore[no-untyped-def]
        c1 = -self.g / self.length * math.cos(float(self.f(x, u, dt=dt)[0]))
        return np.array([[0.5 * dt * dt], [dt + 0.25 * dt**3 * c1]])


class Horizontal:
    """The bob's horizontal offset from the pivot, length * sin(theta) (m)."""

    names = ("bob_x",)

    def __init__(self, length: float = 1.0, sd: float = 0.05) -> None:
        self.length = length
        self.noise_cov = [[sd**2]]

    def h(self, x):  # type: ignore[no-untyped-def]
        return self.length * np.sin(x[..., :1])

    def H(self, x):  # type: ignore[no-untyped-def]
        return np.array([[self.length * math.cos(x[0]), 0.0]])
