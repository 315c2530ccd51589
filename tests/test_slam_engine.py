"""A SLAM Monte Carlo in the numpy engine (engine/slam_stack.py) equals the same runs one
by one through `beliefsim run` (engine/chunks.run_chunk_onerun) bit for bit: the robot's
statistics, the whole state's NEES and dof, the map's error, with standard and
first-estimates Jacobians; and `mc` writes the map's verdict and figure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from beliefsim.engine.chunks import MAP_SERIES, run_chunk_onerun
from beliefsim.engine.driver import resolve_engine, run_seeds
from beliefsim.engine.stacked import run_chunk_stacked
from beliefsim.scenarios import load


@pytest.mark.parametrize("jac", ["standard", "first_estimates"])
def test_the_engine_equals_the_runs_one_by_one(jac: str) -> None:
    sc = load("slam", ["steps=240", f'filter.jacobians="{jac}"'])
    assert resolve_engine("auto", sc, runs=1000) == "numpy"
    seeds = run_seeds(3, 12)
    a = run_chunk_stacked(sc, seeds, 0, True)
    b = run_chunk_onerun(sc, seeds, 0, True)
    for f in ("nees_sum", "nees_count", "sq_pos_sum", "sq_head_sum", "nis_sum", "nis_count"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert set(a.series) == set(MAP_SERIES) == set(b.series)
    for k in MAP_SERIES:
        np.testing.assert_array_equal(a.series[k], b.series[k], err_msg=k)
    for k in a.runs_extra:
        np.testing.assert_array_equal(a.runs_extra[k], b.runs_extra[k], err_msg=k)
    for k in a.kept:
        np.testing.assert_array_equal(a.kept[k], b.kept[k], err_msg=k)
    assert a.series["map_placed_sum"][0, -1] > 3 * len(seeds)  # the runs placed landmarks


def test_mc_writes_the_maps_verdict_and_figure(cli, tmp_path) -> None:
    out = tmp_path / "mc"
    res = cli("mc", "slam", "--runs", "24", "--set", "steps=400", "--out", str(out))
    assert res.code == 0, res.err
    assert "robot and map:" in res.out
    s = json.loads((out / "summary.json").read_text())
    m = s["map"]
    assert m["verdict"]["verdict"] in ("consistent", "overconfident", "pessimistic")
    assert m["mean_dof"] > 3 and m["rmse_m_end"] > 0
    assert (out / "anees-map.png").stat().st_size > 10_000
    with np.load(out / "results.npz") as z:
        dof, lo, hi = z["anees_map_dof"], z["anees_map_lo"], z["anees_map_hi"]
        ok = np.isfinite(lo)
        assert np.all(lo[ok] < dof[ok]) and np.all(dof[ok] < hi[ok])  # the band holds its dof
