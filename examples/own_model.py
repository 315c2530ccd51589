"""Your own models in Python: a kinematic bicycle tracked by bearings from two towers.

Run it: `python examples/own_model.py` (it writes out/own-model/). The models are plain
classes with the methods `beliefsim.models.python` lists; `beliefsim.build_scenario`
checks their Jacobians against finite differences and every filter runs them.
"""

from __future__ import annotations

import numpy as np

import beliefsim as bs


class Bicycle:
    """Kinematic bicycle, state [x, y, theta, v]; inputs: acceleration a (m/s^2) and
    steering angle delta (rad); wheelbase L. Euler steps of dt; noise on a and delta."""

    state_names = ("x", "y", "theta", "v")
    input_names = ("accel", "steer")
    angular = (False, False, True, False)

    def __init__(self, dt: float, wheelbase: float = 2.5) -> None:
        self.dt, self.L = dt, wheelbase
        self.noise_cov = np.diag([0.2**2, np.deg2rad(1.0) ** 2])

    def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
        a, d = u[0], u[1]
        if w is not None:
            a, d = a + w[..., 0], d + w[..., 1]
        th, v = x[..., 2], x[..., 3]
        T = self.dt
        return np.stack(
            [x[..., 0] + T * v * np.cos(th), x[..., 1] + T * v * np.sin(th),
             th + T * v / self.L * np.tan(d), v + T * a],
            axis=-1,
        )  # fmt: skip

    def F_x(self, x, u):  # type: ignore[no-untyped-def]
        T, th, v, d = self.dt, x[2], x[3], u[1]
        return np.array(
            [[1, 0, -T * v * np.sin(th), T * np.cos(th)],
             [0, 1, T * v * np.cos(th), T * np.sin(th)],
             [0, 0, 1, T / self.L * np.tan(d)],
             [0, 0, 0, 1]]
        )  # fmt: skip

    def F_w(self, x, u):  # type: ignore[no-untyped-def]
        T, v, d = self.dt, x[3], u[1]
        return np.array([[0, 0], [0, 0], [0, T * v / self.L / np.cos(d) ** 2], [T, 0]])


class BearingFrom:
    """The bearing (rad, world frame) of the vehicle seen from a tower at (px, py)."""

    names = ("bearing",)
    angular = (True,)

    def __init__(self, px: float, py: float, sigma_deg: float = 0.5) -> None:
        self.p = np.array([px, py])
        self.noise_cov = np.array([[np.deg2rad(sigma_deg) ** 2]])

    def h(self, x):  # type: ignore[no-untyped-def]
        return np.arctan2(x[..., 1] - self.p[1], x[..., 0] - self.p[0])[..., None]

    def H(self, x):  # type: ignore[no-untyped-def]
        dx, dy = x[0] - self.p[0], x[1] - self.p[1]
        q = dx * dx + dy * dy
        return np.array([[-dy / q, dx / q, 0.0, 0.0]])


def scenario(filter_type: bs.FilterType = "ekf") -> bs.Scenario:
    dt = 0.1
    return bs.build_scenario(
        Bicycle(dt),
        [(BearingFrom(-20.0, 0.0), 2), (BearingFrom(20.0, 30.0), 3)],
        initial_state=[0.0, 0.0, 0.0, 5.0],
        initial_cov=np.diag([1.0, 1.0, 0.05, 0.5]).tolist(),
        steps=300,
        dt=dt,
        control=[0.0, 0.05],
        segments=[{"t": 10.0, "steer": -0.05}, {"t": 20.0, "accel": -0.2}],
        filter_type=filter_type,
        name="bicycle-bearings",
        description="a kinematic bicycle tracked by bearings from two towers",
    )


if __name__ == "__main__":
    cmp = bs.compare(scenario(), ["ekf", "ukf", "pf"], seed=1)
    for row in cmp.table:  # RMSE and mean NEES of each filter over the same truth
        rmse, nees = row["rmse_position_m"], row["mean_nees"]
        print(f"{row['filter']}: RMSE {rmse:.3f} m, mean NEES {nees:.2f}")
    print(cmp.records["ekf"].save("out/own-model"))
