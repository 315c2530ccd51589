"""The README's figures that take minutes: printed as the README writes them.

`make bench` runs this (about 10 minutes on the 2-core development machine): the
consistency of the PF on q2b over Monte Carlo batches (its runs go one by one
through the one-run path), the associations of slam-clutter over 100 runs each (run
by run too), and the cost per step of each filter on q2b as `beliefsim compare`
measures it. The README's other numbers are checked
by tests/test_readme.py in `make test`.
"""

from __future__ import annotations

import time

from beliefsim.comparison import run_filters, scenario_for
from beliefsim.engine.driver import monte_carlo
from beliefsim.scenarios import load


def consistency_row(label: str, overrides: list[str], runs: int) -> str:
    t0 = time.perf_counter()
    r = monte_carlo(load("q2b", overrides), runs, 0)
    s, v = r.summary(), r.verdict
    lo, hi = v["ci95"]
    inside = 100 * (s["fraction_steps_anees_inside_band"] or 0.0)
    row = f"| {label} | {v['value']:.2f} ({lo:.2f} to {hi:.2f}) | {inside:.0f}% | {v['verdict']} |"
    return (
        f"{row}   <- mc q2b {' '.join(overrides)} --runs {runs} ({time.perf_counter() - t0:.0f} s)"
    )


def association_row(label: str, overrides: list[str], runs: int) -> str:
    t0 = time.perf_counter()
    a = monte_carlo(load("slam-clutter", overrides), runs, 0).map_summary()["association"]
    return (
        f"| {label} | {100 * a['fraction_correct']:.2f}% | {a['duplicates']} | "
        f"{a['new_from_clutter']} | {a['missed']} |   <- mc slam-clutter {' '.join(overrides)} "
        f"--runs {runs} ({time.perf_counter() - t0:.0f} s)"
    )


def main() -> None:
    print("Which filter is consistent on q2b (README, `beliefsim mc q2b --filter F --runs 200`):")
    for label, overrides in (
        ("PF, 250 particles", ["filter.type=pf", "filter.particles=250"]),
        ("PF, 1000 particles", ["filter.type=pf", "filter.particles=1000"]),
        ("PF, 4000 particles", ["filter.type=pf", "filter.particles=4000"]),
    ):
        print(consistency_row(label, overrides, 200), flush=True)
    print("Unknown association (README, `beliefsim mc slam-clutter --runs 100`):")
    for label, overrides in (
        ("jcbb", []),
        ("nearest", ['sensors[0].association="nearest"']),
        ("jcbb, the seed's wheel noise", ["motion.noise_cov=[[0.1, 0.0], [0.0, 0.01]]"]),
    ):
        print(association_row(label, overrides, 100), flush=True)
    print("Cost per step on q2b (`beliefsim compare q2b --seed 3`, best of a few runs):")
    for particles in (250, 1000, 2000, 4000):
        names = ["ekf", "ukf", "pf"]
        scs = [scenario_for("q2b", [f"filter.particles={particles}"], 3, n) for n in names]
        costs = {n: 1e6 * per for n, _, per in run_filters(scs)}
        print(
            f"  EKF {costs['ekf']:.1f} us, UKF {costs['ukf']:.0f} us, "
            f"PF with {particles} particles {costs['pf']:.0f} us per step",
            flush=True,
        )


if __name__ == "__main__":
    main()
