"""Writes data/: a pendulum's log with uneven steps (controls.csv holds only the times;
the pendulum has no inputs), its bob's horizontal position read at every 5th step, and
the truth. The truth integrates the pendulum finely (RK4, 20 substeps a step) with a
random angular acceleration held over each step; the filter's model (pendulum_models.py)
is one semi-implicit step: it is a model, not the truth.

    python examples/pendulum/make_data.py      # rewrites examples/pendulum/data/*.csv

tests/test_own_models.py checks that this script gives the files held here byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

G, LENGTH, ACCEL_SD, SENSOR_SD = 9.81, 1.0, 0.1, 0.05


def simulate(seed: int = 3, steps: int = 800) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    dts = rng.uniform(0.005, 0.015, steps)  # uneven steps: 5 to 15 ms
    t = np.concatenate([[0.0], np.cumsum(dts)])
    x = np.empty((steps + 1, 2))
    x[0] = (0.8, 0.0)
    for k, dt in enumerate(dts):
        a_noise = rng.normal(0.0, ACCEL_SD)

        def rate(s: np.ndarray, a: float = a_noise) -> np.ndarray:
            return np.array([s[1], -G / LENGTH * np.sin(s[0]) + a])

        s, h = x[k].copy(), dt / 20
        for _ in range(20):
            k1 = rate(s)
            k2 = rate(s + h / 2 * k1)
            k3 = rate(s + h / 2 * k2)
            k4 = rate(s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[k + 1] = s
    z = LENGTH * np.sin(x[1:, 0]) + rng.normal(0.0, SENSOR_SD, steps)
    return t, x, z


def files() -> dict[str, str]:
    t, x, z = simulate()
    controls = ["t"] + [repr(float(v)) for v in t[1:]]
    meas = ["t,sensor,landmark,bob_x"] + [
        f"{float(t[k + 1])!r},0,,{float(z[k])!r}" for k in range(4, len(z), 5)
    ]
    truth = ["t,theta,omega"] + [f"{float(a)!r},{float(b)!r},{float(c)!r}"
                                 for a, (b, c) in zip(t, x, strict=True)]  # fmt: skip
    return {
        "controls.csv": "\n".join(controls) + "\n",
        "measurements.csv": "\n".join(meas) + "\n",
        "truth.csv": "\n".join(truth) + "\n",
    }


if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "data"
    out.mkdir(exist_ok=True)
    for name, text in files().items():
        (out / name).write_text(text, encoding="utf-8")
        print(f"wrote {out / name}", file=sys.stderr)
