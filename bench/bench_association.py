"""The cost of associating one report against the map's size (issue 21's target: not
quadratic, nor even linear, in the landmarks far away: the candidates come from a k-d
tree over the map).

A robot drives a straight road between two rows of landmarks 4 m apart (unknown
association, JCBB, SLAM, a sensor that sees 10 m; wheel noise small enough that the
robot stays on the road), long enough that the map holds L
landmarks at the end. Two figures per report, over the last quarter of the drive
(where the map is largest): the candidate search (``Associator._candidates``: the k-d
tree over the map, then each candidate's predicted measurement, Jacobian and S) and
the whole association (``Associator._pair``: the candidates, the distances, JCBB). The
baseline, in the same run: the same with every placed landmark a candidate (no spatial
index: the associator's ``max_range`` unset). The filter's own update grows with the
state (EKF-SLAM is O(n^2) per update); it is in neither figure.
"""

from __future__ import annotations

import time
from typing import Any

from beliefsim.scenarios import load
from beliefsim.sim import associate
from beliefsim.sim.runner import run


def scenario(landmarks: int) -> Any:
    """The road with ``landmarks`` landmarks (two rows, 4 m between neighbours)."""
    per_row = landmarks // 2
    lms = [[4.0 * i, side] for i in range(per_row) for side in (-3.0, 3.0)]
    steps = int(4.0 * per_row / 1.0)  # 1 m per step
    return load("slam", [
        f"steps={steps}", "dt=1.0", "control.u_r=10.0", "control.u_l=10.0",
        "initial.state=[-5.0, 0.0, 0.0]", "motion.noise_cov=[[1e-4, 0.0], [0.0, 1e-6]]",
        f"sensors[0].landmarks={lms}",
        "sensors[0].every=1", "sensors[0].max_range=10.0", 'sensors[0].association="jcbb"',
        "sensors[0].confirm_sightings=2", "sensors[0].confirm_within=4",
    ])  # fmt: skip


def timed(landmarks: int, indexed: bool) -> tuple[float, float, float]:
    """Microseconds per report in the candidate search and in the whole association
    over the last quarter of the drive, and the candidates per report there."""
    found: list[tuple[float, int]] = []
    paired: list[float] = []
    cands, pair = associate.Associator._candidates, associate.Associator._pair

    def candidates(self, run_):  # type: ignore[no-untyped-def]
        if not indexed:
            self.max_range = None
        t0 = time.perf_counter()
        out = cands(self, run_)
        found.append((time.perf_counter() - t0, len(out[0])))
        return out

    def pairing(self, run_, zs):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = pair(self, run_, zs)
        paired.append(time.perf_counter() - t0)
        return out

    associate.Associator._candidates = candidates  # type: ignore[method-assign]
    associate.Associator._pair = pairing  # type: ignore[method-assign]
    try:
        run(scenario(landmarks))
    finally:
        associate.Associator._candidates = cands  # type: ignore[method-assign]
        associate.Associator._pair = pair  # type: ignore[method-assign]
    last = found[3 * len(found) // 4 :]
    tail = paired[3 * len(paired) // 4 :]
    return (1e6 * sum(t for t, _ in last) / len(last), 1e6 * sum(tail) / len(tail),
            sum(c for _, c in last) / len(last))  # fmt: skip


def main() -> None:
    print("association per report (JCBB), the map's landmarks L at the end; k-d tree against")
    print("every placed landmark a candidate:")
    print("       L   candidates   search: k-d   every one   association: k-d   every one")
    for L in (100, 200, 400):  # 800: EKF-SLAM itself takes tens of minutes (O(n^2) a step)
        a, b, c = timed(L, True)
        d, e, f = timed(L, False)
        print(
            f"  {L:6d}  {c:5.1f} / {f:5.1f}  {a:10.0f} us  {d:7.0f} us  {b:14.0f} us  {e:7.0f} us"
        )


if __name__ == "__main__":
    main()
