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


def test_plot_draws_monte_carlo_batches_side_by_side(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`beliefsim plot MC1 MC2`: the README's figure, the standard EKF-SLAM's robot ANEES
    against the first-estimates one's, each on the band, and robot and map likewise; a
    run record among them, or batches of different lengths, is one line, exit 2."""
    from PIL import Image

    from conftest import assert_refused

    a, b, r = tmp_path / "std", tmp_path / "fej", tmp_path / "one"
    fej = 'filter.jacobians="first_estimates"'
    assert cli("mc", "slam", "--runs", "4", "--set", "steps=120", "--out", str(a)).code == 0
    assert cli("mc", "slam", "--runs", "4", "--set", "steps=120", "--set", fej,
               "--out", str(b)).code == 0  # fmt: skip
    out = tmp_path / "together"
    res = cli("plot", str(a), str(b), "--out", str(out))
    assert res.code == 0, res.err
    for name in ("anees.png", "anees-map.png"):
        with Image.open(out / name) as im:
            assert im.size[0] > 600
    from beliefsim.api import load_record
    from beliefsim.viz.mc_figures import batches_figure

    ma, mb = load_record(a), load_record(b)
    fig = batches_figure([("std", ma.scenario, ma.arrays, ma.verdict),
                          ("fej", mb.scenario, mb.arrays, mb.verdict)], "anees")  # fmt: skip
    api = ma.plot("anees-map", mb, labels=["std", "fej"])  # the API's way
    assert any(ln.get_label().startswith("fej (") for ln in api.axes[0].get_lines())
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    std = next(v for k, v in lines.items() if k.startswith("std (time-averaged"))
    assert np.array_equal(std.get_ydata(), ma.arrays["anees"][np.isfinite(ma.arrays["anees"])])
    assert f"{ma.verdict['value']:.2f}" in std.get_label()
    assert cli("run", "slam", "--set", "steps=120", "--out", str(r)).code == 0
    assert_refused(cli("plot", str(a), str(r), "--out", str(tmp_path / "x")), "plot",
                   "expected Monte Carlo records only", tmp_path / "x")  # fmt: skip
    c = tmp_path / "short"
    assert cli("mc", "slam", "--runs", "2", "--set", "steps=80", "--out", str(c)).code == 0
    assert_refused(cli("plot", str(a), str(c), "--out", str(tmp_path / "y")), "plot",
                   "expected batches on one time axis", tmp_path / "y")  # fmt: skip
