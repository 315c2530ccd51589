"""Filter step time: beliefsim's one-run path against filterpy on the same recorded data.

For q1 (KF) and q2b (EKF): simulate one run, then time
  - beliefsim: ``run_filter`` over the run's events (predict every step, update every 8th),
    record keeping and the NEES of every row included;
  - filterpy: KalmanFilter / ExtendedKalmanFilter fed the same controls and measurements,
    the way a filterpy user writes it (F, Q computed each step; the last estimate kept
    in Python lists).
Both are timed in this process, interleaved, best of ``--repeat``; the ratio is printed.
Run with `make bench` (installs filterpy through the `bench` extra).
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from functools import partial

import numpy as np

from beliefsim.angles import wrap
from beliefsim.filters import registry
from beliefsim.scenarios import load
from beliefsim.sim import run_filter, simulate


def _best_interleaved(fns, repeat: int) -> list[float]:
    """Best wall time of each function, run alternately (one warm-up round first)."""
    best = [math.inf] * len(fns)
    for r in range(repeat + 1):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            if r:
                best[i] = min(best[i], time.perf_counter() - t0)
    return best


def filterpy_q1(sc, sim):
    from filterpy.kalman import KalmanFilter

    m = sc.filter_motion()
    s = sc.filter_sensors()[0]
    kf = KalmanFilter(dim_x=2, dim_z=2, dim_u=2)
    kf.x = np.array(sc.initial_state, dtype=float)
    kf.P = np.array(sc.initial_cov, dtype=float)
    kf.F = np.asarray(m.A)
    kf.B = np.asarray(m.B)
    kf.Q = m.dt**2 * m.noise_cov
    kf.H = np.asarray(s.C)
    kf.R = s.noise_cov
    track = sim.sensors[0]
    every = sc.sensors[0].every
    means, covs = [], []

    def go() -> None:
        kf.x = np.array(sc.initial_state, dtype=float)
        kf.P = np.array(sc.initial_cov, dtype=float)
        means.clear()
        covs.clear()
        j = 0
        for k in range(1, sc.steps + 1):
            kf.predict(u=sim.controls[k - 1])
            means.append(kf.x.copy())
            covs.append(kf.P.copy())
            if k % every == 0:
                kf.update(track.z[j])
                j += 1
                means.append(kf.x.copy())
                covs.append(kf.P.copy())

    return go, means


def filterpy_q2b(sc, sim):
    from filterpy.kalman import ExtendedKalmanFilter

    m = sc.filter_motion()
    s = sc.filter_sensors()[0]
    M = np.asarray(s.landmark)
    T, r, L = m.dt, m.wheel_radius, m.wheelbase

    class DDEKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            v = r * 0.5 * (u[0] + u[1])
            om = r / L * (u[0] - u[1])
            th = self.x[2]
            self.x = np.array(
                [
                    self.x[0] + T * v * math.cos(th),
                    self.x[1] + T * v * math.sin(th),
                    wrap(th + T * om),
                ]
            )

    def Hj(x):
        dx, dy = M[0] - x[0], M[1] - x[1]
        q = dx * dx + dy * dy
        rq = math.sqrt(q)
        return np.array([[-dx / rq, -dy / rq, 0.0], [dy / q, -dx / q, -1.0]])

    def hx(x):
        dx, dy = M[0] - x[0], M[1] - x[1]
        return np.array([math.hypot(dx, dy), wrap(math.atan2(dy, dx) - x[2])])

    def resid(a, b):
        d = a - b
        d[1] = wrap(d[1])
        return d

    ekf = DDEKF(dim_x=3, dim_z=2)
    ekf.R = s.noise_cov
    Sw = m.noise_cov
    track = sim.sensors[0]
    every = sc.sensors[0].every
    means: list[np.ndarray] = []

    def go() -> None:
        ekf.x = np.array(sc.initial_state, dtype=float)
        ekf.P = np.array(sc.initial_cov, dtype=float)
        means.clear()
        j = 0
        for k in range(1, sc.steps + 1):
            u = sim.controls[k - 1]
            th = ekf.x[2]
            v = r * 0.5 * (u[0] + u[1])
            ekf.F = np.array(
                [
                    [1.0, 0.0, -T * v * math.sin(th)],
                    [0.0, 1.0, T * v * math.cos(th)],
                    [0.0, 0.0, 1.0],
                ]
            )
            W = np.array([[T * math.cos(th), 0.0], [T * math.sin(th), 0.0], [0.0, T]])
            ekf.Q = W @ Sw @ W.T
            ekf.predict(u=u)
            means.append(ekf.x.copy())
            if k % every == 0:
                ekf.update(track.z[j], Hj, hx, residual=resid)
                j += 1
                ekf.x[2] = wrap(ekf.x[2])
                means.append(ekf.x.copy())

    return go, means


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    for name, ref in (("q1", filterpy_q1), ("q2b", filterpy_q2b)):
        sc = load(name, seed=1)
        sim = simulate(sc)
        filt = registry.make(sc.filter.type, np.random.default_rng(0))
        rec = run_filter(sc, sim, filt)
        go, fp_means = ref(sc, sim)
        go()
        ours = rec.mean[1:]
        # same data, same answer: the two implementations agree
        err = float(np.max(np.abs(np.array(fp_means) - ours)))
        steps = sc.steps
        t_ours, t_fp = _best_interleaved([partial(run_filter, sc, sim, filt), go], args.repeat)
        print(
            f"{name}: {steps} steps, {len(sim.sensors[0].steps)} updates | "
            f"beliefsim {1e6 * t_ours / steps:7.2f} us/step | "
            f"filterpy {1e6 * t_fp / steps:7.2f} us/step | "
            f"ratio filterpy/beliefsim {t_fp / t_ours:5.2f}x | max |diff| {err:.1e}"
        )


if __name__ == "__main__":
    main()
