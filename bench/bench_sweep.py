"""The sweep against the batches it is made of (issue 14's targets).

A 5 x 5 grid of q2b (process x measurement noise scale) at --runs runs per cell:
1. the whole sweep in one process against the sum of the 25 Monte Carlo batches'
   own compute (engine.driver.monte_carlo, in-process, the same settings): target
   within 1.3x (no per-cell start-up tax);
2. the sweep on a Dask LocalCluster of two worker processes against --workers 2:
   target within 1.3x.
Whole-process times of the command as a user types it are printed beside them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from beliefsim.engine.driver import monte_carlo
from beliefsim.scenarios import load
from beliefsim.sweeps import cell_scenario, cells_of, run_sweep

Q = [0.5, 1.0, 1.5, 2.0, 4.0]
R = [0.5, 1.0, 1.5, 2.0, 4.0]
GRID = [("filter.process_noise_scale", Q), ("filter.measurement_noise_scale", R)]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=2000)
    args = p.parse_args()
    runs = args.runs
    cells = cells_of(GRID, ["ekf"])
    scs = [cell_scenario("q2b", [], c, 0) for c in cells]
    monte_carlo(scs[0], 64, 0, engine="numpy")  # warm imports

    t0 = time.perf_counter()
    for sc in scs:
        monte_carlo(sc, runs, 0, engine="auto")
    batches = time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_sweep("q2b", GRID, ["ekf"], runs, 0, Path(tmp) / "one")
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_sweep("q2b", GRID, ["ekf"], runs, 0, Path(tmp) / "two", workers=2)
        two = time.perf_counter() - t0
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            run_sweep(
                "q2b", GRID, ["ekf"], runs, 0, Path(tmp) / "dask", dask=cluster.scheduler_address
            )
            dask = time.perf_counter() - t0
        cmd = [sys.executable, "-m", "beliefsim", "sweep", "q2b",
               "--grid", "filter.process_noise_scale=" + ",".join(map(str, Q)),
               "--grid", "filter.measurement_noise_scale=" + ",".join(map(str, R)),
               "--runs", str(runs), "--seed", "0", "--quiet",
               "--out", str(Path(tmp) / "cmd")]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        whole = time.perf_counter() - t0
    print(f"q2b 5 x 5 grid, {runs} runs per cell (EKF, {load('q2b').steps} steps)")
    print(f"  sum of the 25 batches' compute      {batches:7.2f} s")
    ratio = one / batches
    print(
        f"  sweep, one process                  {one:7.2f} s   {ratio:.2f}x the batches (<= 1.3x)"
    )
    print(f"  sweep --workers 2                   {two:7.2f} s")
    ratio = dask / two
    print(
        f"  sweep on a Dask LocalCluster of 2   {dask:7.2f} s   {ratio:.2f}x --workers 2 (<= 1.3x)"
    )
    print(f"  `beliefsim sweep ...` whole process {whole:7.2f} s")


if __name__ == "__main__":
    main()
