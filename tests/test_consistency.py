"""Chi-square consistency of the filters over Monte Carlo runs (fixed seeds, not flaky).

Two statistics per scenario, both with tolerances derived from a variance:

* ANEES at the final step over N runs. With N independent runs of a consistent
  filter, N * ANEES ~ chi2(N n): the two-sided 95% band is chi2_band(n, N).
* The time-averaged NEES per run: i.i.d. over runs with mean n when the filter is
  consistent; its sample mean must lie within 4 standard errors (sample standard
  deviation over runs / sqrt(N)) of n. Time-averaging makes steps correlated, so
  the chi2 band does not apply to it; the run-to-run variance does.

N = 200 runs (the issue's minimum): the final-step band's half-width is then about
14% of n. What each can catch, measured on q1 (and asserted below,
test_what_each_statistic_catches): the final-step band catches Q or R scaled by
2/3 (overconfident: ANEES 2.60, 2.90 above 2.29) but not by 1.5 (pessimistic:
1.94, 1.74 inside [1.73, 2.29]); the time average, with its run-to-run standard
error, catches all four by more than 18 standard errors.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from beliefsim.engine.batch import run_chunk
from beliefsim.metrics import chi2_band
from beliefsim.scenarios import load
from beliefsim.sim import run

RUNS = 200


@cache
def nees_table(name: str, overrides: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray, int]:
    """NEES at the end of every step (N, K) and NIS per update (N, U), with n: the runs of
    seeds 0..N-1, each the run `beliefsim run NAME --seed s` gives, filtered together in
    the numpy engine (40x faster than one by one); three of them are checked here
    against the one-run path."""
    sc = load(name, list(overrides))
    kept = run_chunk(sc, np.arange(RUNS, dtype=np.uint64), keep=True).kept
    nees, nis = kept["nees"][:, 1:], kept["nis"]
    for seed in (0, 101, RUNS - 1):
        rec = run(sc.with_seed(seed))
        np.testing.assert_allclose(nees[seed], rec.nees[rec.step_end()[1:]], rtol=1e-9)
        np.testing.assert_allclose(nis[seed], rec.nis[rec.updates()], rtol=1e-9)
    return nees, nis, len(sc.state_names)


@pytest.mark.parametrize("name", ["q1", "q2a"])
def test_final_step_anees_inside_the_chi2_band(name: str) -> None:
    nees, _, n = nees_table(name)
    lo, hi = chi2_band(n, RUNS)
    anees = float(nees[:, -1].mean())
    assert lo <= anees <= hi, (name, anees, lo, hi)


@pytest.mark.parametrize("name", ["q1", "q2a"])
def test_time_averaged_nees_equals_the_state_dimension(name: str) -> None:
    nees, _, n = nees_table(name)
    per_run = np.nanmean(nees[:, 1:], axis=1)  # k = 1 has a singular P in q2a: NaN there
    se = per_run.std(ddof=1) / np.sqrt(RUNS)
    assert abs(per_run.mean() - n) <= 4 * se, (name, per_run.mean(), se)


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_nis_is_consistent(name: str) -> None:
    _, nis, _ = nees_table(name)
    m = 2
    lo, hi = chi2_band(m, RUNS)
    # NIS at the last update across runs: a chi2 band, like the ANEES
    assert lo <= nis[:, -1].mean() <= hi
    per_run = nis.mean(axis=1)
    se = per_run.std(ddof=1) / np.sqrt(RUNS)
    assert abs(per_run.mean() - m) <= 4 * se


def test_a_mistuned_filter_is_caught() -> None:
    # The same statistics that pass a consistent filter reject a mistuned one.
    # Q scaled by 0.1: the filter claims too little uncertainty (NEES too large);
    # Q scaled by 10: too much (NEES too small). The final-step posterior is
    # dominated by the measurement in q1, so the time average over every step,
    # with its run-to-run standard error, is the statistic that has the power.
    for scale, too_big in (("0.1", True), ("10", False)):
        nees, _, n = nees_table("q1", (f"filter.process_noise_scale={scale}",))
        per_run = nees[:, 1:].mean(axis=1)
        se = per_run.std(ddof=1) / np.sqrt(RUNS)
        excess = (per_run.mean() - n) / se
        assert excess > 4 if too_big else excess < -4, (scale, per_run.mean(), se)


@pytest.mark.parametrize(
    ("setting", "final_step_catches"),
    [
        ("filter.process_noise_scale=1.5", False),
        ("filter.measurement_noise_scale=1.5", False),
        ("filter.process_noise_scale=0.667", True),
        ("filter.measurement_noise_scale=0.667", True),
    ],
)
def test_what_each_statistic_catches(setting: str, final_step_catches: bool) -> None:
    """Q or R off by 1.5 either way: the time average always catches it; the final-step
    band only when the filter is overconfident (the module docstring says so)."""
    nees, _, n = nees_table("q1", (setting,))
    lo, hi = chi2_band(n, RUNS)
    final = float(nees[:, -1].mean())
    assert (not lo <= final <= hi) == final_step_catches, (setting, final, lo, hi)
    per_run = nees[:, 1:].mean(axis=1)
    z = (per_run.mean() - n) / (per_run.std(ddof=1) / np.sqrt(RUNS))
    assert abs(z) > 4, (setting, z)
