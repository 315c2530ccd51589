"""Monte Carlo consistency: the verdict on a batch of runs and its formulas.

The batch itself runs in the engine (``beliefsim.engine.driver.monte_carlo``); its
record is ``beliefsim.record.mc.MonteCarloResult``. Formulas (n states, m
measurement components, N runs):

- ANEES_k = (1/N_k) sum_i NEES_ik over the N_k runs where NEES is defined at
  step k; consistent filter: N_k ANEES_k ~ chi2(N_k n), band chi2_band(n, N_k).
- ANIS_u likewise per update u, band chi2_band(m, N_u).
- RMSE_k = sqrt((1/N) sum_i ||e_ik||^2) (position; heading wrapped).
- The verdict rests on the per-run time-averaged NEES, i.i.d. over runs: its
  mean over runs with a 95% interval from the run-to-run standard deviation
  (normal, by the central limit theorem), against n. Steps are correlated in
  time, so no chi-square law holds for a time average; per step it does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.metrics import chi2_band

Array = NDArray[np.float64]

#: A verdict off by less than this fraction of n is called a small mismatch in its words.
SLIGHT = 0.10

#: Two-sided z for the verdict's 95% interval.
Z95 = 1.959963984540054


def verdict_of(
    per_run_mean_nees: Array,
    dof: int,
    statistic: str = "time-averaged NEES",
    against: str | None = None,
) -> dict[str, Any]:
    """Consistent, overconfident or pessimistic, from the per-run time-averaged NEES.

    The statistic is its mean over runs; the 95% interval is mean +- 1.96 s/sqrt(N)
    with s the run-to-run standard deviation. n inside: consistent; the interval
    above n: overconfident (errors larger than P claims); below: pessimistic.
    """
    v = per_run_mean_nees[np.isfinite(per_run_mean_nees)]
    N = len(v)
    if N < 2:
        return {"verdict": "undetermined", "reason": "fewer than 2 runs with a defined NEES"}
    mean = float(v.mean())
    se = float(v.std(ddof=1)) / math.sqrt(N)
    lo, hi = mean - Z95 * se, mean + Z95 * se
    if lo > dof:
        word, why = "overconfident", "the filter's covariance is smaller than its errors"
    elif hi < dof:
        word, why = "pessimistic", "the filter's covariance is larger than its errors"
    else:
        word, why = "consistent", "its covariance matches its errors"
    ratio = mean / dof
    if word != "consistent" and abs(ratio - 1.0) < SLIGHT:
        why += f" by {100 * abs(ratio - 1.0):.1f}%, a small but detectable mismatch"
    return {
        "verdict": word,
        "statistic": f"{statistic} per run, mean over runs",
        "value": mean,
        "expected": dof,
        "ci95": [lo, hi],
        "standard_error": se,
        "runs": N,
        "ratio": ratio,
        "words": (
            f"{word}: {statistic} {mean:.3f} (95% interval {lo:.3f} to {hi:.3f}, "
            f"{N} runs) against {against or f'n = {dof}'}: {why}"
        ),
    }


def chi2_bands(dof: int, counts: NDArray[np.int64]) -> tuple[Array, Array]:
    """The two-sided 95% band of a mean of chi2(dof) over each count of runs (NaN at 0)."""
    lo = np.full(len(counts), np.nan)
    hi = np.full(len(counts), np.nan)
    cache: dict[int, tuple[float, float]] = {}
    for i, c in enumerate(counts.tolist()):
        if c > 0:
            if c not in cache:
                cache[c] = chi2_band(dof, c)
            lo[i], hi[i] = cache[c]
    return lo, hi
