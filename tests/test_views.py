"""Geometry of the views, pixels of headless frames, and figures that show their record."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from beliefsim.analysis.geometry import ellipse_axes, ellipse_points
from beliefsim.record.reader import load_run
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import LAYERS, SERIES, TICK_SIZE, TRUTH, View, ViewState


def _rot(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def test_ellipse_semi_axes_lie_along_the_eigenvectors() -> None:
    R = _rot(30.0)
    P = R @ np.diag([4.0, 1.0]) @ R.T
    c = 5.991464547107979
    a, b, ang = ellipse_axes(P, 0.95)
    assert a == pytest.approx(math.sqrt(c * 4.0)) and b == pytest.approx(math.sqrt(c * 1.0))
    assert math.isclose(math.tan(ang), math.tan(math.radians(30.0)), rel_tol=1e-9)
    pts = ellipse_points(np.array([1.0, -2.0]), P, 0.95, n=3601)
    d = np.hypot(pts[:, 0] - 1.0, pts[:, 1] + 2.0)
    assert d.max() == pytest.approx(a, rel=1e-6) and d.min() == pytest.approx(b, rel=1e-5)
    # every point is on the chi-square contour
    e = pts - [1.0, -2.0]
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", e, np.linalg.inv(P), e), c, rtol=1e-9)
    assert ellipse_points(np.zeros(2), P, 0.95, scale=2.0, n=3601)[:, 0].max() == pytest.approx(
        2 * pts[:, 0].max() - 2.0, rel=1e-6
    )


def test_view_fits_with_margins_and_flips_y() -> None:
    v = View((0.0, 10.0, 0.0, 5.0), (800, 600), margin=50)
    x0, y0 = v.px(0.0, 0.0)
    x1, y1 = v.px(10.0, 5.0)
    assert y1 < y0  # y up in the world is up on the screen
    assert min(x0, x1) >= 50 - 1 and max(x0, x1) <= 750 + 1
    assert min(y0, y1) >= 50 - 1 and max(y0, y1) <= 550 + 1
    assert x1 - x0 == pytest.approx(700, abs=1)  # the wider side fills the width
    wx, wy = v.world(*v.px(3.25, 1.5))
    assert wx == pytest.approx(3.25, abs=1 / v.scale) and wy == pytest.approx(1.5, abs=1 / v.scale)
    v.fit((400, 300))
    assert v.px(10.0, 5.0)[0] <= 400


@pytest.fixture(scope="module")
def q2b(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from beliefsim.cli import main

    out = tmp_path_factory.mktemp("v") / "q2b"
    assert main(["run", "q2b", "--seed", "4", "--set", "steps=240", "--out", str(out)]) == 0
    return out


def _only(*names: str) -> ViewState:
    st = ViewState()
    for n in LAYERS:
        st.layers[n] = n in names
    return st


def _near(img: np.ndarray, p: tuple[int, int], colour: tuple[int, int, int], r: int = 1) -> bool:
    x, y = p
    patch = img[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1].reshape(-1, 3)
    return bool(np.any(np.all(patch == colour, axis=1)))


def test_the_truth_colour_lies_along_the_true_path(q2b: Path) -> None:
    rec = load_run(q2b)
    sc = Scene([("ekf", rec)], size=(800, 600))
    e = sc.n_events - 1
    st = _only("truth")
    st.play_time = float(sc.t_disp[e])
    img = sc.render(e, st)
    ends = rec.step_end()
    hits = [_near(img, sc.view.px(*rec.truth[i, :2]), TRUTH) for i in ends[::10].tolist()]
    assert all(hits)
    # and nowhere near the estimate's colour with the estimate layer off
    assert not np.any(np.all(img.reshape(-1, 3) == SERIES[0], axis=1))


def test_the_ellipse_reaches_its_predicted_semi_axes(q2b: Path) -> None:
    rec = load_run(q2b)
    sc = Scene([("ekf", rec)], size=(800, 600))
    e = int(sc.updates[-1])
    st = _only("ellipse")
    st.play_time = float(sc.t_disp[e])
    img = sc.render(e, st)
    a, b, ang = ellipse_axes(rec.cov[e, :2, :2])
    m = rec.mean[e, :2]
    for s_ in (1.0, -1.0):
        for length, th in ((a, ang), (b, ang + math.pi / 2)):
            p = m + s_ * length * np.array([math.cos(th), math.sin(th)])
            assert _near(img, sc.view.px(*p), SERIES[0], r=2), (length, th)
    # and not at 1.2 times the major semi-axis
    far = m + 1.2 * a * np.array([math.cos(ang), math.sin(ang)])
    assert not _near(img, sc.view.px(*far), SERIES[0], r=1)


def test_the_hud_is_drawn_and_frames_change(q2b: Path) -> None:
    rec = load_run(q2b)
    sc = Scene([("ekf", rec)], size=(800, 600))
    e = int(sc.updates[2])
    on = sc.render(e, ViewState(play_time=float(sc.t_disp[e])))
    off_state = ViewState(play_time=float(sc.t_disp[e]))
    off_state.layers["hud"] = False
    off = sc.render(e, off_state)
    box = (slice(0, 90), slice(0, 500))
    assert np.abs(on[box].astype(int) - off[box]).sum() > 10_000  # text in the top left
    assert np.array_equal(on[300:, :], off[300:, :])  # and only there
    frames = [sc.render(i) for i in (0, sc.n_events // 3, sc.n_events - 1)]
    for f in frames:
        assert f.std() > 3  # not blank
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[1], frames[2])


def test_each_figure_shows_the_numbers_of_its_record(q2b: Path) -> None:
    from beliefsim.angles import wrap
    from beliefsim.viz.plots import errors_figure, trajectory_figure, uncertainty_figure

    rec = load_run(q2b)
    ends = rec.step_end()
    fig = errors_figure([("ekf", rec)])
    axes = fig.get_axes()
    for s, ax in enumerate(axes):
        y = ax.get_lines()[0].get_ydata()
        want = rec.truth[ends, s] - rec.mean[ends, s]
        if s == 2:
            want = wrap(want)
        np.testing.assert_allclose(y, want)  # the last error plotted is the record's
    fig = trajectory_figure([("ekf", rec)])
    xs = [ln.get_xdata() for ln in fig.get_axes()[0].get_lines()]
    assert any(len(x) == len(ends) and np.allclose(x, rec.mean[ends, 0]) for x in xs)
    fig = uncertainty_figure([("ekf", rec)])
    tr = fig.get_axes()[0].get_lines()[0].get_ydata()
    np.testing.assert_allclose(tr, np.trace(rec.cov, axis1=1, axis2=2))


# -- nothing hides the robot (issue: the HUD and legend covered the top of the world) ----------


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


@pytest.fixture(scope="module")
def q2b_full(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from beliefsim.cli import main

    out = tmp_path_factory.mktemp("v") / "q2b"
    assert main(["run", "q2b", "--seed", "7", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("size", [(1000, 760), (640, 480), (420, 600), (1400, 500), (800, 800)])
@pytest.mark.parametrize("n_records", [1, 3])
def test_no_panel_covers_the_world_at_any_size_or_record_count(
    q2b_full: Path, size: tuple[int, int], n_records: int
) -> None:
    rec = load_run(q2b_full)
    sc = Scene([(f"filter {i}", rec) for i in range(n_records)], size=size)
    lay = sc.layout
    W, H = size
    for name, r in (("hud", lay.hud), ("legend", lay.legend), ("world", lay.world)):
        assert r[0] >= 0 and r[1] >= 0 and r[0] + r[2] <= W and r[1] + r[3] <= H, name
    assert not _overlap(lay.world, lay.hud) and not _overlap(lay.world, lay.legend)
    assert not _overlap(lay.hud, lay.legend)
    if lay.strip is not None:  # the NEES strip under a legend column: inside, over nothing
        r = lay.strip
        assert r[0] >= 0 and r[1] >= 0 and r[0] + r[2] <= W and r[1] + r[3] <= H
        for other in (lay.world, lay.hud, lay.legend):
            assert not _overlap(r, other)
    x, y, w, h = lay.world
    for p in sc.view.pts(np.concatenate([rec.truth[:, :2], rec.mean[:, :2]])):
        assert x <= p[0] < x + w and y <= p[1] < y + h, p  # every robot position in the world
    # the HUD's tallest content fits its panel: three lines per record at an update
    f = sc.font(14)
    assert lay.hud[3] >= f.get_linesize() * (2 + 3 * n_records)


def test_the_robot_is_visible_in_every_frame_of_the_q2b_gif(cli, q2b_full: Path, tmp_path) -> None:
    from PIL import Image

    out = tmp_path / "q2b.gif"
    r = cli("animate", str(q2b_full), "--save", str(out), "--fps", "2", "--speed", "5", "--quiet")
    assert r.code == 0, r.err
    rec = load_run(q2b_full)
    sc = Scene(
        [(q2b_full.name, rec)], interactive=False
    )  # the command's default size, a file's frames
    times = sc.frame_times(2.0, 5.0)
    hidden = []
    with Image.open(out) as im:
        assert im.n_frames == len(times)
        for i, t in enumerate(times.tolist()):
            im.seek(i)
            img = np.asarray(im.convert("RGB")).astype(int)
            x, y = sc.view.px(*rec.truth[sc.event_at(t), :2])
            patch = img[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3)
            if not (np.abs(patch - TRUTH).max(axis=1) <= 8).any():
                hidden.append(round(t, 2))
    assert not hidden, f"robot hidden at t = {hidden}"


def test_drive_lists_its_own_keys_and_its_status_stays_in_the_hud(q2b: Path) -> None:
    from beliefsim.drive import DRIVE_KEYS

    rec = load_run(q2b)
    sc = Scene([("live", rec)], size=(800, 600), keys_help=DRIVE_KEYS, status_line=True)
    assert "turn" in DRIVE_KEYS and "event" not in DRIVE_KEYS  # the arrows steer in drive
    e = sc.n_events - 1
    a = sc.render(e, ViewState(play_time=float(sc.t_disp[e]), status="wheels 1.00 2.00"))
    b = sc.render(e, ViewState(play_time=float(sc.t_disp[e]), status=""))
    ys, xs = np.nonzero(np.any(a != b, axis=2))
    x, y, w, h = sc.layout.hud
    assert len(ys) and x <= xs.min() and xs.max() < x + w and y <= ys.min() and ys.max() < y + h


def test_text_is_set_in_dejavu_sans() -> None:
    from beliefsim.viz.view import _font_path

    path = _font_path()
    assert path is not None and Path(path).name == "DejaVuSans.ttf" and Path(path).is_file()


def test_figure_legends_sit_beside_the_data_and_estimates_avoid_layer_colours(q2b: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from beliefsim.viz._mpl import BAND, MEASURE, PRIOR, SERIES
    from beliefsim.viz.plots import FIGURES, labels_for

    rec = load_run(q2b)
    records = labels_for([(rec, q2b), (rec, q2b.parent / "other")])
    assert [lab for lab, _ in records] == [f"ekf ({q2b.name})", "ekf (other)"]  # told apart
    assert labels_for([(rec, q2b)])[0][0] == "ekf"  # no folder name when none is needed
    # runs that say what they are (`--set name=...`) are told apart by that, not by folder
    import dataclasses

    named = dataclasses.replace(rec, scenario=dataclasses.replace(rec.scenario, name="dr"))
    got = [lab for lab, _ in labels_for([(rec, q2b), (named, q2b.parent / "other")])]
    assert got == [f"ekf ({rec.scenario.name})", "ekf (dr)"]
    assert not {MEASURE, PRIOR, BAND} & set(SERIES[:4])
    for name, make in FIGURES.items():
        fig = make(records)
        FigureCanvasAgg(fig)
        fig.draw_without_rendering()
        legends = [ax.get_legend() for ax in fig.get_axes() if ax.get_legend()] + fig.legends
        assert legends, name
        for leg in legends:
            box = leg.get_window_extent()
            for ax in fig.get_axes():
                assert not box.overlaps(ax.get_window_extent()), (name, ax.get_title())


def test_monte_carlo_figure_legends_sit_beside_the_data_inside_the_figure() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from beliefsim.engine.driver import monte_carlo
    from beliefsim.scenarios import load
    from beliefsim.viz import mc_figures as mf

    r = monte_carlo(load("q2b", ["steps=80"]), 64, 0)
    made: list = []
    real = mf.figure_bytes
    try:  # keep each figure as it is drawn
        mf.figure_bytes = lambda fig, fmt="png": (made.append(fig), real(fig, fmt))[1]
        mf.mc_figures(r.scenario, r.arrays, r.verdict)
    finally:
        mf.figure_bytes = real
    assert len(made) == 3
    for fig in made:
        FigureCanvasAgg(fig)
        fig.draw_without_rendering()
        whole = fig.bbox
        for leg in [ax.get_legend() for ax in fig.get_axes() if ax.get_legend()] + fig.legends:
            box = leg.get_window_extent()
            assert box.x0 >= whole.x0 - 1 and box.x1 <= whole.x1 + 1  # not cut off
            for ax in fig.get_axes():
                assert not box.overlaps(ax.get_window_extent())


def test_plaza2s_figures_say_what_they_show_at_a_glance() -> None:
    """Plaza2's trajectory figure drew all 1,816 range rays over the paths; now at most
    MAX_MEASUREMENTS, evenly strided, the legend saying so. Its errors figure read
    'bias_0 error ()' and repeated the legend in all four panels."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from beliefsim.scenarios import load
    from beliefsim.sim import run
    from beliefsim.viz.plots import MAX_MEASUREMENTS, errors_figure, trajectory_figure

    rec = run(load(str(Path(__file__).parents[1] / "examples" / "plaza2" / "data")))
    fig = trajectory_figure([("ekf", rec)])
    ax = fig.axes[0]
    rays = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(rays) == 1 and 0 < len(rays[0].get_segments()) <= MAX_MEASUREMENTS
    labels = [t.get_text() for t in fig.legends[0].get_texts()] if fig.legends else [
        t.get_text() for t in ax.get_legend().get_texts()]  # fmt: skip
    assert any("(every 8th of 1,816)" in s for s in labels), labels
    plt.close(fig)
    fig = errors_figure([("ekf", rec)])
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert ylabels[:3] == ["x error (m)", "y error (m)", "theta error (rad)"]
    assert ylabels[3:] == [
        "turn_bias error (rad/s)",
        "bias_0 error (m)",
        "scale_0 error (fraction)",
    ]
    assert sum(a.get_legend() is not None for a in fig.axes) == 1
    assert any("no truth for bias_0" in t.get_text() for t in fig.axes[4].texts)
    plt.close(fig)
    import dataclasses  # no truth at all (Victoria Park): no "error" in the legend, no line

    blind = dataclasses.replace(rec, truth=np.full_like(rec.truth, np.nan))
    fig = errors_figure([("ekf", blind)])
    legend = next(a.get_legend() for a in fig.axes if a.get_legend() is not None)
    assert [t.get_text() for t in legend.get_texts()] == ["±3σ from P: ekf"]
    plt.close(fig)


def test_q1s_ellipses_are_strided_and_the_mc_figures_use_their_width() -> None:
    """q1's covariance figure drew 200 overlapping ellipses (100 updates); now at most
    MAX_ELLIPSES pairs, the title saying which. The Monte Carlo ANEES/ANIS figures left
    a third of their width blank beside a small legend; their axes now span the figure
    and the legend sits in one row under them."""
    import matplotlib.pyplot as plt

    from beliefsim.engine.driver import monte_carlo
    from beliefsim.scenarios import load
    from beliefsim.sim import run
    from beliefsim.viz.mc_figures import mc_figure
    from beliefsim.viz.plots import MAX_ELLIPSES, covariance_figure

    rec = run(load("q1", seed=7))
    fig = covariance_figure([("kf", rec)])
    ax = fig.axes[0]
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert 0 < len(dashed) <= MAX_ELLIPSES
    assert ax.get_title().endswith("95% covariance ellipses at every 7th update of 100")
    plt.close(fig)
    mc = monte_carlo(load("q2b", ["steps=80"]), 50, 0, engine="numpy")
    for kind in ("anees", "anis"):
        fig = mc_figure(kind, mc.scenario, mc.arrays, mc.verdict)
        box = fig.axes[0].get_position()
        assert box.x1 - box.x0 > 0.85, (kind, box)
        assert fig.axes[0].get_legend() is not None
        plt.close(fig)


def test_a_file_s_frames_show_no_keys_and_a_data_run_s_own_time() -> None:
    """The GIF's HUD listed the window's keys and its legend the layer numbers (which
    mean nothing in a file); Plaza2's HUD said t = 199.598 s where the record says
    3351.9 s for the same row (the HUD counted steps of dt from 0)."""
    from beliefsim.scenarios import load
    from beliefsim.sim import run
    from beliefsim.viz.view import WINDOW_KEYS

    rec = run(load(str(Path(__file__).parents[1] / "examples" / "plaza2" / "data")))
    state = ViewState()
    window = Scene([("ekf", rec)], size=(1000, 760))
    gif = Scene([("ekf", rec)], size=(1000, 760), interactive=False)
    e = len(rec.k) // 2
    assert window.hud_head(e, state)[1] == WINDOW_KEYS
    assert len(gif.hud_head(e, state)) == 1 and gif.keys_help == ""
    assert f"t = {rec.t[e]:7.3f} s" in gif.hud_head(e, state)[0]
    assert rec.t[e] > 3000.0  # Plaza2's log time, not steps of dt from zero
    assert gif.landmark_ids == [0, 1, 2, 3]


def test_a_slam_frame_draws_the_filters_map_at_its_95_percent_ellipses() -> None:
    """Each landmark the filter has placed by a frame's step is drawn where its estimate
    is, with the ellipse's ends of the major axis on the ellipse it records (SLAM)."""
    from beliefsim.scenarios import load
    from beliefsim.sim.runner import run

    rec = run(load("slam", ["steps=200"], seed=1))
    mp = rec.slam
    assert mp is not None
    sc = Scene([("ekf", rec)], size=(800, 600))
    e = sc.n_events - 1
    st = _only("ellipse")
    st.play_time = float(sc.t_disp[e])
    img = sc.render(e, st)
    t = int(np.searchsorted(mp.trace_k, int(rec.k[e]), side="right")) - 1
    placed = np.flatnonzero(np.isfinite(mp.trace_mean[t, :, 0]))
    assert len(placed) >= 3
    for j in placed.tolist():
        M, P = mp.trace_mean[t, j], mp.trace_cov[t, j]
        assert _near(img, sc.view.px(*M), SERIES[0], r=2), j  # its cross
        a, _, ang = ellipse_axes(P)
        for s_ in (1.0, -1.0):
            p = M + s_ * a * np.array([math.cos(ang), math.sin(ang)])
            assert _near(img, sc.view.px(*p), SERIES[0], r=2), (j, s_)
    unplaced = np.flatnonzero(~np.isfinite(mp.trace_mean[t, :, 0]))
    truth = np.array(rec.scenario.sensors[0].landmarks)
    ax, ay, aw, ah = sc.layout.world
    for j in unplaced.tolist():  # nothing of the filter's colour at a landmark not placed
        x, y = sc.view.px(*truth[j])
        if ax + 3 <= x < ax + aw - 3 and ay + 3 <= y < ay + ah - 3:  # in view, not the legend
            assert not _near(img, (x, y), SERIES[0], r=3), j


def test_a_legend_column_holds_the_nees_strip_on_its_band(q2b_full: Path) -> None:
    """The space under a legend in a column (GIF frames had a blank third): one run's
    NEES so far on the 95% band of chi2(3), drawn only where the column has room."""
    from beliefsim.viz.panels import BAND

    rec = load_run(q2b_full)
    sc = Scene([("ekf", rec)], size=(1000, 760), interactive=False)
    assert sc.layout.strip is not None
    img = sc.render(len(rec.k) - 1)
    x, y, w, h = sc.layout.strip
    box = img[y : y + h, x : x + w].reshape(-1, 3)
    assert (box == BAND).all(axis=1).mean() > 0.2  # the band
    assert (box == SERIES[0]).all(axis=1).sum() > 200  # the NEES line
    early = sc.render(10)[y : y + h, x : x + w].reshape(-1, 3)
    assert (early == SERIES[0]).all(axis=1).sum() < (box == SERIES[0]).all(axis=1).sum() / 5
    wide = Scene([("ekf", rec)], size=(1400, 500), interactive=False)  # a top band: no room
    assert wide.layout.strip is None or wide.layout.strip[3] >= 110


def test_a_maps_anis_is_pooled_by_time_with_its_own_band() -> None:
    """mc-slam's ANIS figure drew one slot per (step, landmark), each with the band of its
    own number of runs: the band jumped within one report. Slots of one time are now
    pooled: the runs' NIS over all of them, with the band chi2(N m)/N of their count N
    (scipy's quantiles here, not the project's)."""
    from scipy import stats

    import beliefsim as bs
    from beliefsim.viz.mc_figures import anis_by_time

    mc = bs.monte_carlo("slam", runs=12, seed=3)
    a = mc.arrays
    t, anis, lo, hi, n = anis_by_time(a, mc.scenario.dt)
    k = a["update_k"]
    assert len(np.unique(k)) < len(k)  # several landmarks per report: there is pooling
    assert len(t) == len(np.unique(k)) and np.all(np.diff(t) > 0)
    m = int(a["nis_dof"][0])
    slots = np.array([np.sum(k == kk) for kk in np.unique(k)])
    busiest = int(np.argmax(np.where(slots > 1, n, -1)))  # a pooled time with most runs
    here = (k == np.unique(k)[busiest]) & np.isfinite(a["anis"]) & (a["anis_runs"] > 0)
    N = a["anis_runs"][here].sum()
    assert slots[busiest] > 1 and N > 0 and n[busiest] == N
    assert anis[busiest] == pytest.approx((a["anis"][here] * a["anis_runs"][here]).sum() / N)
    assert lo[busiest] == pytest.approx(stats.chi2.ppf(0.025, N * m) / N, rel=1e-9)
    assert hi[busiest] == pytest.approx(stats.chi2.ppf(0.975, N * m) / N, rel=1e-9)
    fig = mc.plot("anis")
    label = fig.axes[0].get_legend_handles_labels()[1][0]
    assert "N = measurements at that time, over runs and landmarks" in label


def test_a_one_run_consistency_figure_says_how_much_lies_in_the_band() -> None:
    """The one-run consistency figure's NEES label gives the share of steps inside the
    95% band of chi2(n) (computed here with scipy's quantiles from the record's NEES)."""
    from scipy import stats

    import beliefsim as bs

    rec = bs.run(bs.load_scenario("q2b"), seed=7)
    ends = rec.step_end()
    v = rec.nees[ends][np.isfinite(rec.nees[ends])]
    lo, hi = stats.chi2.ppf([0.025, 0.975], 3)
    pct = 100.0 * np.mean((v >= lo) & (v <= hi))
    labels = rec.plot("consistency").axes[0].get_legend_handles_labels()[1]
    assert any(f"{pct:.0f}% of steps in the band" in lab for lab in labels), labels


def test_dead_reckoning_beside_a_filter_does_not_swamp_the_figures() -> None:
    """Plaza2's errors and uncertainty figures drew the filter flat under dead
    reckoning's ±300 m bands (and a ±12 rad heading band). An angle's band now stops at
    ±pi, a panel whose bands lie over 5x apart is scaled to the errors and the narrow
    bands (naming the band that leaves it), and the uncertainty axes go log when the
    records' largest values lie over 20 times apart (here 25); a single record keeps
    its linear axes."""
    import beliefsim as bs

    sc = bs.load_scenario("q2b")
    rec = bs.run(sc, seed=2)
    drift = bs.run(bs.load_scenario("q2b", {"sensors[0].gate": 1e-12}), seed=2)
    fig = rec.plot("errors", drift, labels=["ekf", "dead"])
    theta = fig.axes[2]
    for coll in theta.collections:
        for path in coll.get_paths():
            assert np.abs(path.vertices[:, 1]).max() <= math.pi + 1e-12
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("±3σ beyond the axis: dead" in t for t in texts), texts
    unc = rec.plot("uncertainty", drift, labels=["ekf", "dead"])
    assert unc.axes[0].get_yscale() == "log"
    assert rec.plot("uncertainty").axes[0].get_yscale() == "linear"
    assert "mixed units" in unc.axes[0].get_ylabel()


def test_a_consistency_figure_without_truth_says_so_instead_of_a_bare_band() -> None:
    """Plaza2's truth is the GPS position alone, so no NEES can be computed: its NEES
    panel showed the chi-square band over nothing. It now says why it is empty."""
    import beliefsim as bs

    rec = bs.run(bs.load_scenario("examples/plaza2/data"))
    assert not np.isfinite(rec.nees).any()
    fig = rec.plot("consistency")
    assert len(fig.axes) == 1  # the NIS alone (an empty NEES panel had reset its time axis)
    ax = fig.axes[0]
    title = fig.get_suptitle().replace("\n", " ")
    assert "no NEES: the truth has no turn_bias, bias_0, scale_0" in title
    up = rec.nis[(rec.event == 2) & np.isfinite(rec.nis)]
    t = rec.t[(rec.event == 2) & np.isfinite(rec.nis)]
    lo, hi = ax.get_xlim()
    assert lo <= t.min() and t.max() <= hi and len(ax.get_lines()[0].get_xdata()) == len(up)
    dead = bs.run(bs.load_scenario("examples/plaza2/data", {"sensors[0].gate": 1e-9}))
    both = rec.plot("consistency", dead, labels=["ekf", "dead"]).axes[0]
    assert not any("dead" in t.get_text() for t in both.get_legend().get_texts())


def test_the_hud_names_a_slam_measurement_by_its_map_id_and_the_truths() -> None:
    """slam-clutter's GIF named each measurement by the filter's map id while the stars
    carry the truth's numbers; the HUD now gives both ("map landmark 4 = true 7"), and
    says "clutter" for a measurement of no true landmark."""
    import beliefsim as bs

    rec = bs.run(bs.load_scenario("slam-clutter"), seed=7)
    scene = Scene([("ekf", rec)], interactive=False)
    assert rec.true_landmark is not None
    rows = np.flatnonzero((rec.event == 2) & (rec.landmark >= 0) & np.isfinite(rec.nis))
    differ = [u for u in rows.tolist() if rec.true_landmark[u] >= 0
              and rec.true_landmark[u] != rec.landmark[u]]  # fmt: skip
    assert differ
    u = differ[0]
    want = f"map landmark {int(rec.landmark[u])} = true {int(rec.true_landmark[u])}"
    assert want in scene.update_text(u, rec)[0]


def test_a_gifs_labels_are_whole_and_the_maps_numbers_lie_over_its_ellipses() -> None:
    """Frames looked at one by one: the grid's leftmost x label was cut by the map's edge,
    the NEES strip's scale was written over its curve and past the panel's edge, and the
    filter's ellipses were drawn over the landmarks' numbers (slam-clutter's 5, 6, 11)."""
    import pygame

    import beliefsim as bs

    rec = bs.run(bs.load_scenario("slam-clutter"), seed=7)
    sc = Scene([("ekf", rec)], size=(1000, 760), interactive=False)
    blits: list[tuple[pygame.Rect, pygame.Rect | None]] = []

    class Recording(pygame.Surface):
        def blit(self, source, dest, *a, **kw):  # type: ignore[no-untyped-def, override]
            rect = pygame.Rect(dest[:2], source.get_size())
            blits.append((rect, self.get_clip() if self.get_clip() != self.get_rect() else None))
            return super().blit(source, dest, *a, **kw)

    e = sc.n_events - 1
    surf = Recording((1000, 760))
    sc.draw(surf, e, ViewState(play_time=float(sc.t_disp[e])))
    clipped = [(r, c) for r, c in blits if c is not None]
    assert len(clipped) > 10 and all(c.contains(r) for r, c in clipped)  # no label cut
    assert sc.layout.strip is not None
    strip = pygame.Rect(sc.layout.strip)
    scale = [r for r, c in blits if c is None and strip.contains(r) and r.h < 20]
    assert len(scale) >= 3 and all(r.right <= strip.right - 4 for r in scale)
    img = pygame.surfarray.array3d(surf).transpose(1, 0, 2)
    star = 11 if len(sc.landmarks) < 20 else 7  # the stars' size
    hidden = []  # a landmark's number with something drawn over its glyphs
    for M, j in zip(sc.landmarks, sc.landmark_ids, strict=True):
        cx, cy = sc.view.px(float(M[0]), float(M[1]))
        label = next((r for r, c in clipped if r.topleft == (cx + star, cy - star - 4)), None)
        assert label is not None, j
        glyphs = sc.font(TICK_SIZE).render(str(j), True, TRUTH)
        ink = pygame.surfarray.array_alpha(glyphs).T == 255  # the glyphs' solid pixels
        box = img[label.top : label.bottom, label.left : label.right]
        if (box[ink] == TRUTH).all(axis=1).mean() < 0.95:
            hidden.append(j)
    assert len(hidden) <= 1, hidden  # only where the robot itself passes


def test_a_figures_title_stays_inside_it_beside_a_wide_legend() -> None:
    """slam's, slam-clutter's and pendulum-data's consistency figures lost the start of
    their titles past the left edge: a long legend beside narrow axes, and the title
    centred on the axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    import beliefsim as bs
    from beliefsim.viz.plots import figures_for

    rec = bs.run(bs.load_scenario("slam", {"steps": 300}), seed=7)
    fej = bs.run(bs.load_scenario("slam", {"steps": 300, "filter.jacobians": "first_estimates"}),
                 seed=7)  # fmt: skip
    records = [("ekf (slam)", rec), ("ekf (slam-first-estimates)", fej)]
    for name, make in figures_for(records).items():
        fig = make(records)
        FigureCanvasAgg(fig)
        fig.draw_without_rendering()
        whole = fig.bbox
        texts = [ax.title for ax in fig.axes] + ([fig._suptitle] if fig._suptitle else [])
        for t in texts:
            if t.get_text():
                box = t.get_window_extent()
                assert whole.x0 - 1 <= box.x0 and box.x1 <= whole.x1 + 1, (name, t.get_text())


def test_two_records_ellipses_before_an_update_are_told_apart(q2b_full: Path) -> None:
    """q2b-compare's covariance figure drew both runs' prior ellipses orange and dashed,
    with two identical legend entries; each record's now has its own colour, and the
    estimate's path is in the legend."""
    import dataclasses

    from matplotlib.colors import to_hex

    from beliefsim.viz.plots import covariance_figure

    rec = load_run(q2b_full)
    other = dataclasses.replace(rec, cov=rec.cov * 4.0)
    fig = covariance_figure([("ekf (a)", rec), ("ekf (b)", other)])
    ax = fig.axes[0]
    style = {}
    for line in ax.get_lines():
        if line.get_label().endswith("before update"):
            style[line.get_label()] = (to_hex(line.get_color()), line.get_linestyle())
    assert len(style) == 2 and len(set(style.values())) == 2, style
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "ekf (a): estimate" in labels and "ekf (b): estimate" in labels


def test_a_maps_labels_sit_over_its_ellipses_and_a_crowded_map_under_the_path(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """slam-clutter's trajectory figure hid landmark ids under the ellipses, and Victoria
    Park's 151 full-strength ellipses buried the robot's path: ids now sit above the
    ellipses on a light backing; past MAX_LABELS landmarks the ellipses are thin, faint
    and under the path."""
    import beliefsim as bs
    from beliefsim.viz import maps

    rec = bs.run(bs.load_scenario("slam", {"steps": 300}), seed=7)
    fig = rec.plot("trajectory")
    ax = fig.axes[0]
    ellipses = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 72]
    ids = [t for t in ax.texts if t.get_text().endswith(" s)")]
    assert ellipses and ids
    assert all(t.get_zorder() > max(e.get_zorder() for e in ellipses) for t in ids)
    assert all(t.get_bbox_patch() is not None for t in ids)
    monkeypatch.setattr(maps, "MAX_LABELS", 3)
    ax = rec.plot("trajectory").axes[0]
    path = next(ln for ln in ax.get_lines() if ln.get_label() == "estimate: ekf")
    faint = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 72]
    assert faint and all(e.get_zorder() < path.get_zorder() and e.get_alpha() < 1 for e in faint)
    assert not [t for t in ax.texts if t.get_text().endswith(" s)")]


def test_a_gif_without_a_nees_shows_the_nis_in_its_strip() -> None:
    """plaza2.gif left the right third of every frame blank: its truth has no biases, so
    there is no NEES to draw. The strip shows the NIS per update on chi2(1) instead."""
    import beliefsim as bs
    from beliefsim.viz.panels import BAND

    rec = bs.run(bs.load_scenario("examples/plaza2/data"))
    sc = Scene([("ekf", rec)], size=(1000, 760), interactive=False)
    assert sc.layout.strip is not None and sc._strip_kind() == ("NIS", 1)
    img = sc.render(len(rec.k) - 1)
    x, y, w, h = sc.layout.strip
    box = img[y : y + h, x : x + w].reshape(-1, 3)
    assert (box == BAND).all(axis=1).mean() > 0.2 and (box == SERIES[0]).all(axis=1).sum() > 200
