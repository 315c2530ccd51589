"""Victoria Park (issue 21's targets): EKF-SLAM with the trees' ids known and hidden,
against a full least-squares solution of the same data computed here with GTSAM.

1. Known ids: `beliefsim run examples/victoria-park/data` (in-process, and its whole
   process as a user types it). The reference: GTSAM's Levenberg-Marquardt on the file's
   factor graph with the noise as gtsam's load2D reads it (odometry sigmas 0.01 m,
   0.002 m, 0.002 rad; bearing 0.2 rad, range 0.632 m), started from the filter's
   estimate and, for comparison, from dead reckoning. Printed: both solutions' costs,
   the filtered trajectory's distance to the solution (RMS, largest, at the end), the
   map's, and the filter's position NEES against the solution (2 dof).
2. Hidden ids: `beliefsim run .../hidden-ids.toml` at the default gates and at others
   (a hand sweep of association_gate and new_landmark_gate): sightings on the filter
   landmark their label's sightings mostly went to, wrong, rejected, landmarks.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.sim.runner import run

ROOT = Path(__file__).resolve().parents[1]
VP = ROOT / "examples" / "victoria-park"
GATES = [(0.99, 0.9999), (0.95, 0.999), (0.95, 0.99999), (0.99, 0.999), (0.9, 0.9999)]


def graph(path: Path):  # type: ignore[no-untyped-def]
    """The factor graph of the file, dead reckoning, and the pose keys in chain order."""
    import gtsam
    from gtsam.symbol_shorthand import L, X

    g, dr = gtsam.NonlinearFactorGraph(), gtsam.Values()
    index: dict[int, int] = {}
    ids: dict[int, int] = {}
    pose = gtsam.Pose2()
    for line in path.read_text().splitlines():
        p = line.split()
        if p[0] == "ODOMETRY":
            i, j = int(p[1]), int(p[2])
            if not index:
                index[i] = 0
                dr.insert(X(0), pose)
                g.add(gtsam.PriorFactorPose2(X(0), pose, gtsam.noiseModel.Diagonal.Sigmas(
                    np.array([1e-4, 1e-4, 1e-5]))))  # fmt: skip
            d = gtsam.Pose2(float(p[3]), float(p[4]), float(p[5]))
            c = [float(v) for v in p[6:]]
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.sqrt([c[0], c[3], c[5]]))
            index[j] = len(index)
            g.add(gtsam.BetweenFactorPose2(X(index[i]), X(index[j]), d, noise))
            pose = pose.compose(d)
            dr.insert(X(index[j]), pose)
        else:
            i, lm, x, y, v1 = int(p[1]), int(p[2]), float(p[3]), float(p[4]), float(p[5])
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([math.sqrt(v1 / 10), math.sqrt(v1)]))
            if lm not in ids:
                ids[lm] = len(ids)
                dr.insert(L(ids[lm]), dr.atPose2(X(index[i])).transformFrom(gtsam.Point2(x, y)))
            g.add(gtsam.BearingRangeFactor2D(X(index[i]), L(ids[lm]), gtsam.Rot2(math.atan2(y, x)),
                                             math.hypot(x, y), noise))  # fmt: skip
    return g, dr, len(index), len(ids)


def solve(g, start):  # type: ignore[no-untyped-def]
    import gtsam

    prm = gtsam.LevenbergMarquardtParams()
    prm.setMaxIterations(200)
    return gtsam.LevenbergMarquardtOptimizer(g, start, prm).optimize()


def positions(v, K: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    from gtsam.symbol_shorthand import X

    return np.array([[v.atPose2(X(k)).x(), v.atPose2(X(k)).y()] for k in range(K)])


def distances(a: np.ndarray, b: np.ndarray) -> str:
    n = np.linalg.norm(a - b, axis=1)
    rms = math.sqrt(float((n**2).mean()))
    return f"RMS {rms:.2f} m, largest {n.max():.2f} m, at the end {n[-1]:.2f} m"


def main() -> None:
    import gtsam
    from gtsam.symbol_shorthand import L, X

    data = VP / "data"
    t0 = time.perf_counter()
    rec = run(load(str(data)))
    took = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "beliefsim", "run", str(data), "--out", str(Path(d) / "r")]
        t1 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        whole = time.perf_counter() - t1
    s = summarize(rec)
    print(f"Victoria Park, ids known: {s['landmarks_estimated']} landmarks, "
          f"{s['updates_applied']} updates; the filter {took:.1f} s in-process, "
          f"`beliefsim run examples/victoria-park/data` {whole:.1f} s whole process")  # fmt: skip
    g, dr, K, n_lm = graph(VP / "victoria_park.txt")
    ends = rec.step_end()
    est, cov = rec.mean[ends], rec.cov[ends]
    assert rec.slam is not None
    start = gtsam.Values()
    for k in range(K):
        start.insert(X(k), gtsam.Pose2(*est[k, :3]))
    for j in range(n_lm):
        start.insert(L(j), gtsam.Point2(*rec.slam.mean[j]))
    t1 = time.perf_counter()
    from_filter = solve(g, start)
    from_dr = solve(g, dr)
    print(f"  GTSAM Levenberg-Marquardt ({time.perf_counter() - t1:.1f} s for both): cost "
          f"{g.error(from_filter):,.0f} started from the filter, {g.error(from_dr):,.0f} "
          f"from dead reckoning ({g.error(from_dr) / g.error(from_filter):.0f}x)")  # fmt: skip
    ls = positions(from_filter, K)
    print(f"  filter against the solution: {distances(est[:, :2], ls)}")
    print(f"  dead reckoning against it: {distances(positions(dr, K), ls)}")
    far = distances(positions(from_dr, K), ls)
    print(f"  the dead-reckoning start's solution against it: {far}")
    lm = np.array([[from_filter.atPoint2(L(j))[0], from_filter.atPoint2(L(j))[1]]
                   for j in range(n_lm)])  # fmt: skip
    n = np.linalg.norm(rec.slam.mean[:n_lm] - lm, axis=1)
    print(f"  the filter's final map against the solution's: RMS {math.sqrt((n**2).mean()):.2f} m, "
          f"largest {n.max():.2f} m")  # fmt: skip
    e = est[1:, :2] - ls[1:]
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(cov[1:, :2, :2]), e)
    print(f"  the filter's position NEES against the solution: mean {nees.mean():.2f} "
          f"(2 dof), median {np.median(nees):.2f}")  # fmt: skip

    print("Victoria Park, ids hidden (JCBB; confirm_sightings 1):")
    print("  association_gate  new_landmark_gate  right    wrong  rejected  landmarks  (151 trees)")
    for gate, new in GATES:
        sets = [f"sensors[0].association_gate={gate}", f"sensors[0].new_landmark_gate={new}"]
        h = summarize(run(load(str(data / "hidden-ids.toml"), sets)))
        a = h["association"]
        m = a["measurements"]
        print(f"  {gate:<16}  {new:<17}  {100 * a['correct'] / m:5.1f}%  {a['wrong']:5d}  "
              f"{a['missed']:8d}  {h['landmarks_estimated']:9d}"
              + ("   (the defaults)" if (gate, new) == GATES[0] else ""))  # fmt: skip


if __name__ == "__main__":
    main()
