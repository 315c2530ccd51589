"""The Python API (beliefsim.api) against the command line: the same bytes, the same
summaries, the same tables."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import beliefsim as bs
from beliefsim.record.writer import _json_ready


def test_the_top_level_names() -> None:
    for name in ("load_scenario", "run", "load_record", "monte_carlo", "compare", "RunRecord"):
        assert name in bs.__all__ and getattr(bs, name) is not None
    with pytest.raises(AttributeError):
        bs.nothing_here  # noqa: B018


def test_run_save_gives_the_bytes_of_beliefsim_run(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    sc = bs.load_scenario("q2b", {"filter.process_noise_scale": 4.0})
    rec = bs.run(sc, seed=7)
    rec.save(tmp_path / "api")
    args = ["run", "q2b", "--seed", "7", "--set", "filter.process_noise_scale=4", "--out"]
    assert cli(*args, str(tmp_path / "cli")).code == 0
    for name in ("scenario.toml", "steps.csv", "summary.json"):
        assert (tmp_path / "api" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    back = bs.load_record(tmp_path / "api")
    assert isinstance(back, bs.RunRecord)
    for name in ("k", "event", "mean", "cov", "z", "nu", "nis", "nees"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    assert back.summary == rec.summary


def test_columns_are_the_steps_csv_table(tmp_path: Path) -> None:
    import csv

    rec = bs.run("q2b", seed=3)
    rec.save(tmp_path / "r")
    rows = list(csv.reader((tmp_path / "r" / "steps.csv").read_text().splitlines()))
    assert list(rec.columns) == rows[0]
    for c, name in enumerate(rows[0]):
        if name == "event":
            assert rec[name].tolist() == [r[c] for r in rows[1:]]
            continue
        want = np.array([float(r[c]) if r[c] else np.nan for r in rows[1:]])
        np.testing.assert_array_equal(rec[name].astype(float), want)
    df = rec.to_dataframe()
    assert list(df.columns) == rows[0] and len(df) == len(rows) - 1
    with pytest.raises(KeyError, match="est_x"):
        rec["est_q"]


def test_monte_carlo_summary_equals_beliefsim_mc(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    mc = bs.monte_carlo("q2b", runs=256, seed=2, engine="numpy")
    assert cli("mc", "q2b", "--runs", "256", "--seed", "2", "--engine", "numpy", "--quiet",
               "--out", str(tmp_path / "m")).code == 0  # fmt: skip
    file = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert json.loads(json.dumps(_json_ready(mc.summary))) == file
    mc.save(tmp_path / "api")
    for name in ("summary.json", "results.npz", "scenario.toml"):
        assert (tmp_path / "api" / name).read_bytes() == (tmp_path / "m" / name).read_bytes()
    back = bs.load_record(tmp_path / "m")
    assert isinstance(back, bs.MonteCarlo) and back.summary["verdict"] == mc.summary["verdict"]
    for kind in ("anees", "anis", "rmse"):
        assert mc.plot(kind).axes
    assert "<table>" in mc._repr_html_() and "verdict" in mc._repr_html_()


def test_compare_returns_the_records_and_the_table(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    cmp = bs.compare("q2b", ["ekf", "ukf"], seed=3)
    assert list(cmp.records) == ["ekf", "ukf"]
    assert cli("compare", "q2b", "--filters", "ekf,ukf", "--seed", "3", "--out",
               str(tmp_path / "c")).code == 0  # fmt: skip
    file = json.loads((tmp_path / "c" / "compare.json").read_text())
    for mine, theirs in zip(cmp.table, file["filters"], strict=True):
        for key in ("filter", "rmse_position_m", "mean_nees", "mean_nis"):
            assert mine[key] == theirs[key]
    assert cmp.records["ukf"].summary["filter"] == "ukf"
    np.testing.assert_array_equal(cmp.records["ekf"].truth, cmp.records["ukf"].truth)


def test_every_figure_and_the_notebook_views() -> None:
    rec = bs.run("q2b", seed=1)
    other = bs.run("q2b", seed=1, filter_type="ukf")
    for kind in bs.api.RUN_FIGURES:
        fig = rec.plot(kind, other)
        assert fig.axes, kind
    html = rec._repr_html_()
    assert "RMSE position" in html and "data:image/png;base64" in html
    with pytest.raises(bs.api.BeliefsimError, match="expected one of"):
        rec.plot("nope")


def test_animate_gives_a_gif_a_notebook_shows(tmp_path: Path) -> None:
    rec = bs.run(bs.load_scenario("q2b", {"steps": 80}))
    anim = rec.animate(fps=5, speed=20, size=(320, 240))
    assert anim.data[:6] in (b"GIF87a", b"GIF89a")
    assert anim._repr_html_().startswith('<img src="data:image/gif;base64,')
    anim.save(tmp_path / "a.gif")
    assert (tmp_path / "a.gif").read_bytes() == anim.data


def test_overrides_as_a_dict_equal_set_and_bad_ones_name_the_field() -> None:
    from beliefsim.errors import ScenarioError
    from beliefsim.scenarios import load

    a = bs.load_scenario("q2b", {"sensors[0].every": 4, "initial.state": [10.0, 0.0, 0.1]})
    b = load("q2b", ["sensors[0].every=4", "initial.state=[10.0, 0.0, 0.1]"])
    assert a == b
    with pytest.raises(ScenarioError, match=r"sensors\[0\].every: expected a positive integer"):
        bs.load_scenario("q2b", {"sensors[0].every": 0})


def test_run_with_another_filter_keeps_the_noise_model() -> None:
    sc = bs.load_scenario("q2b", {"filter.process_noise_scale": 2.0, "filter.alpha": 0.5,
                                  "filter.type": "ukf"})  # fmt: skip
    rec = bs.run(sc, filter_type="pf")
    assert rec.scenario.filter.type == "pf"
    assert rec.scenario.filter.process_noise_scale == 2.0


def test_report_and_presets_from_python(tmp_path: Path) -> None:
    assert bs.presets() == ("q1", "q2a", "q2b", "slam", "slam-clutter")
    rec = bs.run("q2b", seed=2)
    other = bs.run("q2b", seed=2, filter_type="ukf")
    written = bs.report([rec, other], tmp_path / "r.html")
    assert tmp_path / "r.html" in written and (tmp_path / "r.md").is_file()
    assert "ukf" in (tmp_path / "r.md").read_text()
    assert (tmp_path / "r_records" / "0" / "steps.csv").is_file()


def test_bs_report_stays_a_function_after_the_reporting_package_is_imported(
    tmp_path: Path,
) -> None:
    """The report package once shared the name `report` with the API function: importing
    it (as the CLI or a sweep does) replaced `bs.report` by the module in that process,
    and the second call raised "'module' object is not callable". In a fresh process,
    with the package imported first, two calls both write their report."""
    import subprocess
    import sys

    code = (
        "import beliefsim as bs, beliefsim.reporting, beliefsim.cli, beliefsim.sweeps\n"
        "import sys\n"
        "rec = bs.run(bs.load_scenario('q1', {'steps': 40}), seed=1)\n"
        "for i in (1, 2):\n"
        "    bs.report([rec], sys.argv[1] + f'/r{i}.html')\n"
        "print(type(bs.report).__name__)\n"
    )
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                       text=True, check=False, env={**os.environ, "MPLBACKEND": "Agg"})  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["function"]
    assert (tmp_path / "r1.html").is_file() and (tmp_path / "r2.html").is_file()


def test_one_record_class_whichever_floor_made_it() -> None:
    """A record has one class (issue 19): the API's RunRecord is the record floor's, a
    record the runner made draws itself once the API is imported, and before that its
    plot says how to get the views in one line (a fresh process: nothing imported)."""
    import subprocess
    import sys

    from beliefsim.record.model import RunRecord as FloorRecord
    from beliefsim.sim.runner import run as run_scenario

    assert bs.RunRecord is FloorRecord
    rec = run_scenario(bs.load_scenario("q1", {"steps": 20}).with_seed(3))
    assert type(bs.run(bs.load_scenario("q1", {"steps": 20}), seed=3)) is type(rec)
    assert rec.summary["steps"] == 20 and len(rec["est_x"]) == len(rec.k)
    assert rec.plot("errors").axes  # the views registered by the API, imported above
    assert "<table>" in rec._repr_html_()
    code = (
        "from beliefsim.scenarios import load\n"
        "from beliefsim.sim.runner import run\n"
        "import sys\n"
        "rec = run(load('q1'))\n"
        "assert 'beliefsim.api' not in sys.modules\n"
        "try:\n"
        "    rec.plot()\n"
        "except Exception as e:\n"
        "    print(type(e).__name__, e)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=False, env={**os.environ, "MPLBACKEND": "Agg"})  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("BeliefsimError RunRecord.plot: the views are registered by the API")


def test_the_literal_types_name_exactly_the_filters_and_engines_there_are() -> None:
    from typing import get_args

    from beliefsim.engine.driver import ENGINES
    from beliefsim.filters import registry

    assert sorted(get_args(bs.FilterType)) == sorted(registry.names())
    assert sorted(get_args(bs.EngineName)) == sorted(ENGINES)


def test_to_dataframe_without_pandas_names_the_extra_that_installs_it(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import sys

    rec = bs.run(bs.load_scenario("q1", {"steps": 16}), seed=1)
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if it were not installed
    with pytest.raises(bs.api.BeliefsimError, match=r"pip install 'beliefsim\[notebook\]'"):
        rec.to_dataframe()


def test_the_notebook_extra_installs_what_opens_and_runs_the_tutorials() -> None:
    """`pip install 'beliefsim[notebook]'` must bring a Jupyter front end and nbclient
    (the README's `jupyter lab notebooks/` and `jupyter execute`), not only the kernel."""
    from importlib.metadata import requires

    extra = [r.split(";")[0].strip() for r in requires("beliefsim") or [] if "notebook" in r]
    names = {r.split(">")[0].split("<")[0].split("=")[0].strip() for r in extra}
    assert {"pandas", "ipykernel", "ipywidgets", "jupyterlab", "nbclient"} <= names, names
