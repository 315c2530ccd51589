"""The batched Monte Carlo engine: throughput, the whole `mc`, memory and cold start.

Every figure is a ratio against a baseline measured in this same run:

1. Filtering throughput (truth and measurements given, filter steps per second):
   one chunk's truth is simulated once and filtered repeatedly (`filter_chunk`).
2. A reference cost (not a floor): drawing the same number of normals into memory,
   plus the sin/cos of two angles per step (truth and filter), for N runs. The
   compiled kernels draw their normals in registers and never write them, so a
   whole `mc` can beat it (q2b does).
3. The whole Monte Carlo (`monte_carlo`: draws from every run's own streams,
   simulation, filtering, statistics) against a plain script doing the same work
   the way a filterpy user would (numpy simulation step by step, filterpy's
   KalmanFilter / ExtendedKalmanFilter), timed on a few runs and scaled to N.
4. Peak memory of `beliefsim mc q2b --runs N` (a child process's max RSS).
5. Cold start of `beliefsim run q1` against `python -c "import numpy"`.

Run with `make bench` (or `python bench/bench_engine.py --runs 100000`).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

import baselines
from beliefsim.engine.batch import filter_chunk, simulate_chunk
from beliefsim.engine.draws import draw_chunk
from beliefsim.engine.driver import AUTO_COMPILE_RUN_STEPS, monte_carlo
from beliefsim.scenarios import load
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import schedule


def filtering_rate_numba(name: str, runs: int, chunk: int, own: bool = False) -> float | None:
    """The compiled kernel (truth + filter fused: its truth costs a few % of the total);
    noise given (drawn beforehand, read from memory) or, with ``own``, drawn by the
    kernel itself from every run's streams (more work, no memory traffic)."""
    from beliefsim.engine import fast

    if not fast.available() or (own and not fast.fuses(load(name))):
        return None
    sc = load(name)
    seeds = np.arange(chunk, dtype=np.uint64)
    d = None if own else draw_chunk(sc, seeds, layout="time")
    fast.filter_chunk_fast(sc, d, seeds)  # compile / load the cache
    reps = max(1, runs // chunk)
    t0 = time.perf_counter()
    for _ in range(reps):
        fast.filter_chunk_fast(sc, d, seeds)
    return reps * chunk * sc.steps / (time.perf_counter() - t0)


def filtering_rate(name: str, runs: int, chunk: int) -> float:
    sc = load(name)
    seeds = np.arange(chunk, dtype=np.uint64)
    truth = simulate_chunk(sc, draw_chunk(sc, seeds))
    reps = max(1, runs // chunk)
    filter_chunk(sc, truth, seeds)  # warm-up
    t0 = time.perf_counter()
    for _ in range(reps):
        filter_chunk(sc, truth, seeds)
    dt = time.perf_counter() - t0
    return reps * chunk * sc.steps / dt


def _rate_after_barrier(args: tuple[str, int, int, Any]) -> float:
    name, runs, chunk, barrier = args
    sc = load(name)
    seeds = np.arange(chunk, dtype=np.uint64)
    truth = simulate_chunk(sc, draw_chunk(sc, seeds))
    filter_chunk(sc, truth, seeds)  # warm-up
    barrier.wait()  # both processes filter at the same time
    reps = max(1, runs // chunk)
    t0 = time.perf_counter()
    for _ in range(reps):
        filter_chunk(sc, truth, seeds)
    return reps * chunk * sc.steps / (time.perf_counter() - t0)


def filtering_rate_processes(name: str, runs: int, chunk: int, procs: int) -> float:
    """The numpy path on several cores the way `mc --workers` uses them: one process
    per core, each filtering its own chunks, started together; the summed rate."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(procs, mp_context=ctx) as pool:
        barrier = manager.Barrier(procs)
        args = [(name, runs // procs, chunk, barrier)] * procs
        return float(sum(pool.map(_rate_after_barrier, args)))


def normals_per_run(sc: Scenario) -> int:
    """The standard normals one run draws: initial state, process noise, measurements."""
    K, m = sc.steps, sc.truth_motion()
    return (
        K * m.nw
        + m.n
        + sum(len(schedule(K, s.every)) * len(s.measurement_names) for s in sc.sensors)
    )


def reference_seconds(name: str, runs: int) -> float:
    """Bulk normals for `runs` runs plus 2 sin/cos per step with numpy on one core,
    measured on a slice and scaled: into buffers already touched (a fresh 100 MB array
    costs more in page faults than the drawing), the trig 4096 angles at a time."""
    sc = load(name)
    K = sc.steps
    per_run = normals_per_run(sc)
    g = np.random.default_rng(0)
    sample = min(runs, 4096)
    buf = np.empty(per_run * sample)
    g.standard_normal(out=buf)  # touch every page (np.zeros would not: calloc)
    ang = np.random.default_rng(1).uniform(-3, 3, (K, sample))
    out = np.empty(sample)
    t0 = time.perf_counter()
    g.standard_normal(out=buf)
    t1 = time.perf_counter()
    trig = 0.0
    if "theta" in sc.state_names:
        for row in ang:
            for _ in range(2):  # the truth's heading and the filter's
                np.cos(row, out=out)
                np.sin(row, out=out)
        trig = time.perf_counter() - t1
    return ((t1 - t0) + trig) * runs / sample


def reference_compiled_seconds(name: str, runs: int) -> float | None:
    """The reference with the engine's compiled generator: each run's normals drawn from
    its own seeded stream into a buffer (no layout) plus 2 sin/cos per step with the
    kernels' own polynomial sin/cos (what q2b's kernel computes; libm's would cost more
    and not be a fair reference), on one core, measured on a slice, scaled to `runs` and divided
    by the cores (ideal scaling)."""
    try:
        import numba
    except ImportError:
        return None
    from beliefsim.engine import _rng
    from beliefsim.engine.seeding import generate_state_u64, pool

    sc = load(name)
    K = sc.steps
    per_run = normals_per_run(sc)
    tables = _rng.ziggurat_tables()
    sample = min(runs, 2048)
    words = np.ascontiguousarray(generate_state_u64(pool(np.arange(sample, dtype=np.uint64), 0), 4))
    buf = np.empty(per_run)

    from beliefsim.engine._vmath import sincos

    @numba.njit(cache=False, error_model="numpy")
    def trig(a):  # type: ignore[no-untyped-def]
        acc = 0.0
        for i in range(a.shape[0]):  # the kernels' own sin/cos: the same work
            s, c = sincos(a[i])
            acc += s + c
        return acc

    ang = np.random.default_rng(1).uniform(-3, 3, 2 * K * sample)
    _rng.fill_normals(words, 0, buf, *tables)
    trig(ang[:10])
    t0 = time.perf_counter()
    for r in range(sample):
        _rng.fill_normals(words, r, buf, *tables)
    t1 = time.perf_counter()
    trig_s = 0.0
    if "theta" in sc.state_names:
        trig(ang)
        trig_s = time.perf_counter() - t1
    return ((t1 - t0) + trig_s) * runs / sample / (os.cpu_count() or 1)


def filterpy_script(name: str, runs: int) -> float:
    """Seconds per run of the plain script (simulation + filterpy filter + NEES)."""
    from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

    sc = load(name)
    K, T = sc.steps, sc.dt
    every = sc.sensors[0].every
    m = sc.filter_motion()
    s = sc.filter_sensors()[0]
    u = np.array(sc.control)
    t0 = time.perf_counter()
    for seed in range(runs):
        rng = np.random.default_rng(seed)
        if name == "q1":
            kf = KalmanFilter(dim_x=2, dim_z=2, dim_u=2)
            kf.F, kf.B, kf.H = np.asarray(m.A), np.asarray(m.B), np.asarray(s.C)
            kf.Q, kf.R = m.dt**2 * m.noise_cov, s.noise_cov
            kf.x, kf.P = np.zeros(2), np.zeros((2, 2))
            x = np.zeros(2)
            Lw, Lr = np.linalg.cholesky(m.noise_cov), np.linalg.cholesky(s.noise_cov)
            nees = []
            for k in range(1, K + 1):
                x = x + m.B @ u + T * (Lw @ rng.standard_normal(2))
                kf.predict(u=u)
                if k % every == 0:
                    kf.update(np.asarray(s.C) @ x + Lr @ rng.standard_normal(2))
                e = x - kf.x
                try:
                    nees.append(e @ np.linalg.solve(kf.P, e))
                except np.linalg.LinAlgError:
                    nees.append(math.nan)
        else:
            r, L = m.wheel_radius, m.wheelbase
            v = r * 0.5 * (u[0] + u[1])
            om = r / L * (u[0] - u[1])
            M = np.asarray(s.landmark)
            ekf = ExtendedKalmanFilter(dim_x=3, dim_z=2)
            ekf.R = s.noise_cov
            ekf.x, ekf.P = np.array(sc.initial_state, float), np.zeros((3, 3))
            x = np.array(sc.initial_state, float)
            Lw, Lr = np.linalg.cholesky(m.noise_cov), np.linalg.cholesky(s.noise_cov)

            def hx(p, M=M):  # type: ignore[no-untyped-def]
                d = M - p[:2]
                return np.array([math.hypot(*d), math.atan2(d[1], d[0]) - p[2]])

            def Hj(p, M=M):  # type: ignore[no-untyped-def]
                d = M - p[:2]
                q = d @ d
                return np.array([[-d[0] / q**0.5, -d[1] / q**0.5, 0], [d[1] / q, -d[0] / q, -1]])

            nees = []
            for k in range(1, K + 1):
                w = Lw @ rng.standard_normal(2)
                th = x[2]
                vw = v + w[0]
                x = x + T * np.array([vw * math.cos(th), vw * math.sin(th), om + w[1]])
                th = ekf.x[2]
                ekf.F = np.array(
                    [[1, 0, -T * v * math.sin(th)], [0, 1, T * v * math.cos(th)], [0, 0, 1]]
                )
                W = np.array([[T * math.cos(th), 0], [T * math.sin(th), 0], [0, T]])
                ekf.Q = W @ m.noise_cov @ W.T
                ekf.x = ekf.x + T * np.array([v * math.cos(th), v * math.sin(th), om])
                ekf.P = ekf.F @ ekf.P @ ekf.F.T + ekf.Q
                if k % every == 0:
                    z = hx(x) + Lr @ rng.standard_normal(2)
                    ekf.update(z, Hj, hx)
                e = x - ekf.x
                try:
                    nees.append(e @ np.linalg.solve(ekf.P, e))
                except np.linalg.LinAlgError:
                    nees.append(math.nan)
    return (time.perf_counter() - t0) / runs


def peak_rss_mib(name: str, runs: int) -> float:
    """Max RSS of `beliefsim mc` alone: read by a fresh parent whose only child it is
    (this process's RUSAGE_CHILDREN would also hold the bench's own worker processes)."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "beliefsim", "mc", name, "--runs", str(runs), "--quiet",
               "--out", os.path.join(d, "mc")]  # fmt: skip
        probe = (
            "import resource, subprocess, sys; "
            "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
        )
        out = subprocess.run(
            [sys.executable, "-c", probe, *cmd], check=True, capture_output=True, text=True
        )
    return float(out.stdout.strip()) / 1024.0


def _best_process(cmd: list[str], repeat: int = 3, env: dict[str, str] | None = None) -> float:
    """Best wall time of ``cmd`` as a fresh process, as a user types it."""
    t = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
        t = min(t, time.perf_counter() - t0)
    return t


def whole_process_mc(runs: int = 1000) -> None:
    """`beliefsim mc q2b --runs 1000` as a user types it: against importing numpy and
    matplotlib.pyplot (target <= 3x), and with an empty compile cache (NUMBA_CACHE_DIR,
    as after a fresh install) against `--engine numpy` (target <= 1.5x)."""
    with tempfile.TemporaryDirectory() as d:

        def mc(*extra: str, env: dict[str, str] | None = None, repeat: int = 3) -> float:
            out = os.path.join(d, "mc")
            cmd = [sys.executable, "-m", "beliefsim", "mc", "q2b", "--runs", str(runs),
                   "--quiet", "--out", out, *extra]  # fmt: skip
            return _best_process(cmd, repeat, env)

        base = _best_process([sys.executable, "-c", "import numpy, matplotlib.pyplot"])
        auto = mc()
        print(f"whole process: mc q2b --runs {runs} {auto:.2f} s, import numpy + "
              f"matplotlib.pyplot {base:.2f} s -> {auto / base:.2f}x (target <= 3x)")  # fmt: skip
        cold = {**os.environ, "NUMBA_CACHE_DIR": os.path.join(d, "empty-cache")}
        numpy_t = mc("--engine", "numpy", env=cold)
        auto_cold = mc(env=cold, repeat=1)
        print(f"empty compile cache: mc q2b --runs {runs} {auto_cold:.2f} s, --engine numpy "
              f"{numpy_t:.2f} s -> {auto_cold / numpy_t:.2f}x (target <= 1.5x)")  # fmt: skip
        ukf = mc("--filter", "ukf", "--runs", str(2 * runs), repeat=1)
        ekf = mc("--engine", "numpy", "--runs", str(2 * runs), repeat=1)
        sc_u, sc_e = load("q2b", ["filter.type=ukf"]), load("q2b")
        t0 = time.perf_counter()
        monte_carlo(sc_u, 2 * runs, 0)
        t1 = time.perf_counter()
        monte_carlo(sc_e, 2 * runs, 0, engine="numpy")
        t2 = time.perf_counter()
        print(f"mc q2b --filter ukf --runs {2 * runs}: {ukf:.2f} s, the EKF (--engine numpy) "
              f"{ekf:.2f} s -> {ukf / ekf:.1f}x (target <= 10x); in-process {t1 - t0:.2f} s "
              f"vs {t2 - t1:.2f} s -> {(t1 - t0) / (t2 - t1):.1f}x")  # fmt: skip
        for big in (runs, 100 * runs):
            first = os.path.join(d, f"cache-{big}")
            env = {**os.environ, "NUMBA_CACHE_DIR": first}
            cmd = [sys.executable, "-m", "beliefsim", "mc", "q2b", "--runs", str(big), "--quiet",
                   "--engine", "numba", "--out", os.path.join(d, "mcb")]  # fmt: skip
            c0 = _best_process(cmd, 1, env)  # compiles
            c1 = _best_process(cmd, 1, env)  # from the cache
            print(f"--engine numba, mc q2b --runs {big}: first after install {c0:.1f} s, "
                  f"then {c1:.1f} s (what auto spares a batch under "
                  f"{AUTO_COMPILE_RUN_STEPS // 1_000_000} M run-steps)")  # fmt: skip


def first_big_batch_after_install(runs: int = 100_000) -> None:
    """Issue 19's first-use stall: `mc q2b --runs 100000` as a user types it with an empty
    compile cache (a fresh install) under `auto` against `--engine numpy` (target: no
    slower), then `beliefsim compile`, then `auto` again (decision 0018)."""
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": os.path.join(d, "cache")}

        def mc(*extra: str) -> float:
            cmd = [sys.executable, "-m", "beliefsim", "mc", "q2b", "--runs", str(runs),
                   "--quiet", "--out", os.path.join(d, "mc"), *extra]  # fmt: skip
            return _best_process(cmd, 1, env)

        auto_cold = mc()
        numpy_t = mc("--engine", "numpy")
        build = _best_process([sys.executable, "-m", "beliefsim", "compile"], 1, env)
        auto_warm = mc()
        print(f"mc q2b --runs {runs}, empty compile cache: auto {auto_cold:.1f} s, --engine "
              f"numpy {numpy_t:.1f} s -> {auto_cold / numpy_t:.2f}x (target <= 1x + noise); "
              f"beliefsim compile {build:.1f} s; then auto {auto_warm:.1f} s")  # fmt: skip


def pf_batch_vs_run_by_run(runs: int = 100) -> None:
    """The particle filter's Monte Carlo (q2b, 1000 particles): its numpy batch
    (engine/stacked.py: particles of every run stacked through the one PF) against the
    one-run path run by run, in one process, the same runs (equal statistics)."""
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_pf

    sc = load("q2b", ["filter.type=pf"])
    seeds = np.arange(runs, dtype=np.uint64)
    t0 = time.perf_counter()
    a = run_chunk_pf(sc, seeds)
    t1 = time.perf_counter()
    b = run_chunk_onerun(sc, seeds, 0, False)
    t2 = time.perf_counter()
    d = float(np.nanmax(np.abs(a.run_mean_nees - b.run_mean_nees)))
    print(f"PF q2b, {runs} runs of 1000 particles: batch {t1 - t0:.2f} s, run by run "
          f"{t2 - t1:.2f} s -> {(t2 - t1) / (t1 - t0):.2f}x faster (mean NEES per run "
          f"equal to {d:.1e})")  # fmt: skip


def cold_start() -> tuple[float, float]:
    """Best of 5 of `beliefsim run q1` and of `python -c "import numpy"`, each a fresh process.

    The package's bytecode is compiled first, as `pip install` does for a wheel (numpy's
    is): an editable install under PYTHONDONTWRITEBYTECODE=1, as on these machines,
    would otherwise compile every module from source at each start (some 35 ms).
    """
    import beliefsim

    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", os.path.dirname(beliefsim.__file__)],
        check=True,
    )

    def best(cmd: list[str]) -> float:
        t = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            t = min(t, time.perf_counter() - t0)
        return t

    with tempfile.TemporaryDirectory() as d:
        ours = best([sys.executable, "-m", "beliefsim", "run", "q1", "--out", os.path.join(d, "r")])
    return ours, best([sys.executable, "-c", "import numpy"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100_000)
    ap.add_argument("--chunk", type=int, default=4096)
    ap.add_argument("--script-runs", type=int, default=10)
    args = ap.parse_args()
    N = args.runs
    print(f"N = {N} runs; numpy {np.__version__}, {os.cpu_count()} CPUs")
    best: dict[str, float] = {}  # the fastest filtering rate of each scenario
    for name, target, target_fast in (("q1", 40e6, 400e6), ("q2b", 15e6, 80e6)):
        rate = filtering_rate(name, N, args.chunk)
        big = filtering_rate(name, N, 4 * args.chunk)
        best[name] = max(rate, big)
        print(f"{name}: filtering (numpy path) {rate / 1e6:8.1f} M steps/s   "
              f"target {target / 1e6:.0f} M: {rate / target:5.2f}x of it "
              f"({big / 1e6:.1f} M with chunks of {4 * args.chunk} runs)")  # fmt: skip
        cores = os.cpu_count() or 1
        if cores > 1:
            par = filtering_rate_processes(name, N, args.chunk, cores)
            print(f"{name}: filtering (numpy path, {cores} processes as mc --workers {cores}) "
                  f"{par / 1e6:8.1f} M steps/s: {par / target:5.2f}x the target")  # fmt: skip
        fast_rate = filtering_rate_numba(name, N, args.chunk)
        if fast_rate is None:
            print(f"{name}: compiled path: numba not installed (pip install 'beliefsim[fast]')")
        else:
            best[name] = max(rate, fast_rate)
            print(f"{name}: filtering (numba, incl. truth) {fast_rate / 1e6:8.1f} M steps/s   "
                  f"target {target_fast / 1e6:.0f} M: {fast_rate / target_fast:5.2f}x")  # fmt: skip
            own = filtering_rate_numba(name, N, args.chunk, own=True)
            if own is not None:
                print(f"{name}: filtering (numba, incl. truth, drawing its own noise) "
                      f"{own / 1e6:8.1f} M steps/s")  # fmt: skip
    for name in ("q1", "q2b"):
        sc = load(name)
        floor = reference_seconds(name, N)
        floor_c = reference_compiled_seconds(name, N)
        if floor_c is not None:
            print(f"{name}: reference (normals drawn to memory by the compiled generator, "
                  f"the kernels' sin/cos, ideal {os.cpu_count()} cores) {floor_c:6.2f} s "
                  f"(numpy reference: bulk normals and libm sin/cos, one core: "
                  f"{floor:6.2f} s)")  # fmt: skip
            floor = floor_c
        per_script = filterpy_script(name, args.script_runs)
        for engine in ("numpy", "auto"):
            t0 = time.perf_counter()
            res = monte_carlo(sc, N, 0, chunk=args.chunk, engine=engine)
            whole = time.perf_counter() - t0
            t0 = time.perf_counter()
            monte_carlo(sc, N, 0, chunk=args.chunk, workers=2, engine=engine)
            whole2 = time.perf_counter() - t0
            print(
                f"{name} [{res.engine}]: mc {whole:6.2f} s (2 workers {whole2:6.2f} s) | reference "
                f"{floor:6.2f} s -> {whole / floor:4.2f}x it (2 workers {whole2 / floor:4.2f}x)"
                f" | filterpy script {per_script * 1e3:6.2f} ms/run (timed on "
                f"{args.script_runs} runs, scaled to {N}) -> {per_script * N / whole:7.1f}x faster "
                f"(2 workers {per_script * N / whole2:7.1f}x)"
            )
    rss = peak_rss_mib("q2b", N)
    print(f"q2b: peak memory of `beliefsim mc q2b --runs {N}`: {rss:.0f} MiB (target < 1024)")
    whole_process_mc()
    pf_batch_vs_run_by_run()
    first_big_batch_after_install()
    ours, numpy_t = cold_start()
    print(f"cold start: beliefsim run q1 {ours:.3f} s, import numpy {numpy_t:.3f} s -> "
          f"{ours / numpy_t:.2f}x (target <= 2x)")  # fmt: skip
    # last: JAX leaves a thread pool behind that slows what runs after it
    other_tools(best, args.chunk)


def other_tools(best: dict[str, float], chunk: int) -> None:
    """The same filter batched by JAX (vmap) and, for q1, simdkalman, on one chunk."""
    for name in ("q1", "q2b"):
        sc = load(name)
        seeds = np.arange(chunk, dtype=np.uint64)
        truth = simulate_chunk(sc, draw_chunk(sc, seeds))
        ours = filter_chunk(sc, truth, seeds).run_mean_nees
        others = [
            (
                "JAX vmap (jit, float64), covariance per run",
                baselines.jax_vmap(sc, truth.x, truth.z[0]),
            )
        ]
        if name == "q1":  # like for like: beliefsim's q1 path computes P once for all runs
            others.append(
                (
                    "JAX vmap (jit, float64), covariance shared as beliefsim's q1 path",
                    baselines.jax_vmap_shared_cov(sc, truth.x, truth.z[0]),
                )
            )
            others.append(
                ("simdkalman, covariance per run", baselines.simdkalman_q1(sc, truth.x, truth.z[0]))
            )
        for label, got in others:
            if got is None:
                print(f"{name}: {label}: not installed (pip install 'beliefsim[bench]')")
                continue
            secs, nees = got
            rate = chunk * sc.steps / secs
            agree = float(np.max(np.abs(nees - ours) / ours))
            print(f"{name}: {label} {rate / 1e6:8.2f} M steps/s (its NEES = ours to {agree:.0e}) "
                  f"-> beliefsim's fastest path {best[name] / rate:6.1f}x faster")  # fmt: skip


if __name__ == "__main__":
    main()
