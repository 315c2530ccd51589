"""A SLAM Monte Carlo in the numpy engine against the same runs one by one (issue 20's
target: 1,000 runs of the ``slam`` preset at least 10x faster than run by run).

Both sides run in this process: ``monte_carlo(..., engine="numpy")`` over --runs runs,
and ``run_chunk_onerun`` (``beliefsim run`` per seed, the statistics formed the same
way) over --sample of them, scaled to --runs; both give the same numbers bit for bit
(tests/test_slam_engine.py). The whole-process time of `beliefsim mc slam --runs N`
as a user types it is printed beside them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from beliefsim.engine.chunks import run_chunk_onerun
from beliefsim.engine.driver import monte_carlo, run_seeds
from beliefsim.scenarios import load


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--sample", type=int, default=40, help="runs timed one by one")
    args = p.parse_args()
    sc = load("slam")
    monte_carlo(load("slam", ["steps=80"]), 8, 0, engine="numpy")  # warm imports

    t0 = time.perf_counter()
    monte_carlo(sc, args.runs, 0, engine="numpy")
    engine = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_chunk_onerun(sc, run_seeds(0, args.runs)[: args.sample], 0)
    one = (time.perf_counter() - t0) / args.sample * args.runs
    ratio = one / engine
    verdict = "meets" if ratio >= 10 else "misses"
    print(f"slam ({sc.steps} steps), {args.runs} runs:")
    print(f"  numpy engine       {engine:8.1f} s")
    print(f"  run by run         {one:8.1f} s  ({args.sample} runs timed, scaled)")
    print(f"  ratio              {ratio:8.1f}x  ({verdict} the 10x target)")
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "beliefsim", "mc", "slam", "--runs", str(args.runs),
               "--out", str(Path(d) / "mc")]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        print(f"  `beliefsim mc slam --runs {args.runs}` whole process: "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
