"""Your own world (SPEC): landmark maps, control schedules, a driven session replayed.

Each behaviour is checked against something independent of the code under test: an
EKF written here from the SPEC's formulas, the geometry of the truth, the bytes of a
second run.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest

from beliefsim.engine.driver import monte_carlo
from beliefsim.errors import ScenarioError
from beliefsim.models import BearingOnly, RangeBearing, RangeOnly
from beliefsim.record.reader import load_run
from beliefsim.record.writer import steps_csv, write_run
from beliefsim.scenarios import dumps, from_dict, load, read_preset
from beliefsim.sim.live import LiveSession
from beliefsim.sim.runner import run

#: r = 0.1, L = 0.3: v = 0.5 m/s; u_r - u_l = 0.6 gives a turn rate of 0.2 rad/s
#: (a circle of radius 2.5 m in 10 pi s), left then right: a figure eight.
LAP = 10 * math.pi
MAP = [[3.0, 3.0], [-3.0, 3.0], [3.0, -3.0], [-3.0, -3.0], [0.0, 6.5], [0.0, -6.5]]


def figure_eight(**sensor: object) -> dict[str, object]:
    raw = read_preset("q2b")
    raw["steps"] = 700
    raw["dt"] = 0.1
    raw["initial"] = {"state": [0.0, 0.0, 0.0], "cov": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]}
    raw["control"] = {
        "u_r": 5.3,
        "u_l": 4.7,
        "segments": [{"t": LAP, "u_r": 4.7, "u_l": 5.3}, {"t": 2 * LAP, "u_r": 5.3, "u_l": 4.7}],
    }
    raw["sensors"] = [
        {
            "type": "range_bearing",
            "every": 5,
            "landmarks": MAP,
            "max_range": 4.0,
            "noise_cov": [[0.05, 0.0], [0.0, 0.004]],
        }
        | sensor
    ]
    return raw


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def ekf_by_hand(rec, Sw, R, r=0.1, L=0.3):  # type: ignore[no-untyped-def]
    """The SPEC's EKF, written out here: Euler prior, sequential range/bearing updates."""
    sc = rec.scenario
    T = sc.dt
    x = np.array(sc.initial_state, dtype=float)
    P = np.array(sc.initial_cov, dtype=float)
    means, covs = [x.copy()], [P.copy()]
    cols = [sc.measurement_names.index(m) for m in ("range", "bearing")]
    for e in range(1, len(rec.k)):
        if rec.event[e] == 1:
            ur, ul = rec.u[e]
            v, om = r * (ur + ul) / 2, r / L * (ur - ul)
            th = x[2]
            F = np.array([[1, 0, -T * v * math.sin(th)], [0, 1, T * v * math.cos(th)], [0, 0, 1]])
            W = np.array([[T * math.cos(th), 0], [T * math.sin(th), 0], [0, T]])
            x = np.array(
                [x[0] + T * v * math.cos(th), x[1] + T * v * math.sin(th), wrap(th + T * om)]
            )
            P = F @ P @ F.T + W @ Sw @ W.T
        else:
            M = np.array(sc.sensors[rec.sensor[e]].landmarks[rec.landmark[e]])
            d = M - x[:2]
            q = d @ d
            zh = np.array([math.sqrt(q), wrap(math.atan2(d[1], d[0]) - x[2])])
            H = np.array(
                [[-d[0] / math.sqrt(q), -d[1] / math.sqrt(q), 0], [d[1] / q, -d[0] / q, -1]]
            )
            nu = rec.z[e, cols] - zh
            nu[1] = wrap(nu[1])
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ nu
            x[2] = wrap(x[2])
            IKH = np.eye(3) - K @ H
            P = IKH @ P @ IKH.T + K @ R @ K.T
        means.append(x.copy())
        covs.append(P.copy())
    return np.array(means), np.array(covs)


def test_figure_eight_among_a_map_matches_an_ekf_written_here() -> None:
    sc = from_dict(figure_eight())
    rec = run(sc)
    Sw = np.array(sc.filter.process_noise_cov)
    R = np.array(sc.filter.measurement_noise_cov[0])
    means, covs = ekf_by_hand(rec, Sw, R)
    np.testing.assert_allclose(rec.mean, means, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.cov, covs, rtol=0, atol=1e-9)
    assert len(set(rec.landmark[rec.updates()].tolist())) == len(MAP)  # the whole map is seen


def test_exactly_the_landmarks_in_range_are_used_in_order() -> None:
    sc = from_dict(figure_eight())
    rec = run(sc)
    M = np.array(MAP)
    ends = rec.step_end()
    report_steps = range(5, sc.steps + 1, 5)
    up = rec.updates()
    for k in report_steps:
        x = rec.truth[ends[k]]
        want = [i for i in range(len(M)) if math.hypot(*(M[i] - x[:2])) <= 4.0]
        got = rec.landmark[up[rec.k[up] == k]].tolist()
        assert got == want, k
    # no step had all of them in view, and some had none
    counts = [np.sum(rec.k[up] == k) for k in report_steps]
    assert max(counts) < len(M) and min(counts) == 0


def test_one_landmark_in_a_list_is_q2b() -> None:
    raw = read_preset("q2b")
    sensor = raw["sensors"][0]
    sensor["landmarks"] = [sensor.pop("landmark")]
    listed = run(from_dict(raw))
    seed = run(load("q2b"))
    for name in ("k", "event", "u", "truth", "mean", "cov", "z", "nu", "nis", "nees"):
        np.testing.assert_array_equal(getattr(listed, name), getattr(seed, name), err_msg=name)
    header = steps_csv(listed).splitlines()[0].split(",")
    assert header[:7] == ["k", "t", "event", "sensor", "landmark", "u_r", "u_l"]
    assert steps_csv(seed).splitlines()[0].split(",")[:5] == ["k", "t", "event", "u_r", "u_l"]


def test_two_landmark_sensors_share_columns_and_the_record_reads_back(tmp_path: Path) -> None:
    raw = figure_eight()
    second = dict(raw["sensors"][0])  # type: ignore[index]
    second |= {"type": "range", "every": 7, "landmarks": [[0.0, 0.0]], "noise_cov": [[0.02]]}
    second.pop("max_range")
    raw["sensors"] = [raw["sensors"][0], second]  # type: ignore[index]
    sc = from_dict(raw)
    assert sc.measurement_names == ("range", "bearing")
    rec = run(sc)
    write_run(rec, tmp_path / "r")
    back = load_run(tmp_path / "r")
    for name in ("k", "sensor", "landmark", "z", "nu", "mean", "cov"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "r" / "steps.csv").read_text())))
    s1 = [r for r in rows if r["sensor"] == "1"]
    assert s1 and all(r["z_bearing"] == "" and r["z_range"] != "" for r in s1)
    assert all(r["sensor"] == r["landmark"] == "" for r in rows if r["event"] != "update")


@pytest.mark.parametrize(
    "model",
    [
        RangeBearing(np.array([3.0, -1.0]), np.eye(2)),
        RangeOnly(np.array([3.0, -1.0]), np.eye(1), bias=0.7),
        RangeOnly(np.array([3.0, -1.0]), np.eye(1), bias=0.7, bias_state=3),
        BearingOnly(np.array([3.0, -1.0]), np.eye(1)),
    ],
    ids=["range_bearing", "range", "range_bias_state", "bearing"],
)
def test_landmark_jacobians_match_finite_differences(model) -> None:  # type: ignore[no-untyped-def]
    """Every column, the estimated bias's too (x[3] where the model has one), against
    central differences; and h against its formula written here (SPEC: range
    sqrt(dx^2 + dy^2) + bias + x[bias_state], bearing atan2(dy, dx) - theta wrapped)."""
    rng = np.random.default_rng(4)
    n = 4 if getattr(model, "bias_state", None) is not None else 3
    for _ in range(20):
        x = rng.uniform(-5, 5, n)
        H = model.H(x)
        assert H.shape == (model.m, n)
        num = np.empty_like(H)
        for c in range(n):
            dx = np.zeros(n)
            dx[c] = 1e-6
            num[:, c] = model.residual(model.h(x + dx), model.h(x - dx)) / 2e-6
        np.testing.assert_allclose(H, num, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(model.H(x[None])[0], H)  # a stack gives the same rows
        r = math.hypot(3.0 - x[0], -1.0 - x[1])
        b = math.remainder(math.atan2(-1.0 - x[1], 3.0 - x[0]) - x[2], 2 * math.pi)
        want = {"range_bearing": [r, b], "range": [r + 0.7], "bearing": [b]}.get(
            "range_bearing" if model.m == 2 else "bearing" if model.angular[0] else "range"
        )
        if n == 4:
            want = [r + 0.7 + x[3]]
            assert H[0, 3] == 1.0  # the bias adds one to one
        np.testing.assert_allclose(model.h(x), want, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize(("kind", "cov"), [("range", [[0.05]]), ("bearing", [[0.004]])])
def test_range_only_and_bearing_only_maps_filter(kind: str, cov: list[list[float]]) -> None:
    raw = figure_eight(type=kind, noise_cov=cov)
    raw["sensors"][0].pop("max_range")  # type: ignore[index]
    for filt in ("ekf", "ukf"):
        raw["filter"] = {"type": filt}
        rec = run(from_dict(raw))
        assert rec.scenario.measurement_names == (kind,)
        ends = rec.step_end()
        err = np.hypot(*(rec.mean[ends, :2] - rec.truth[ends, :2]).T)
        # every landmark always seen: 0.10-0.13 m over seeds 0-3 for either filter and
        # sensor (their spread about 0.01 m), so 0.16 leaves room for a seed, not a bug
        assert np.sqrt(np.mean(err**2)) < 0.16, filt
        assert np.isfinite(rec.nis[rec.updates()]).all()


def test_segments_change_the_inputs_at_the_right_step() -> None:
    sc = from_dict(figure_eight())
    rec = run(sc)
    u = rec.u[rec.event == 1]  # the input of step k = 1..K
    t_prev = np.arange(sc.steps) * sc.dt
    first = t_prev < LAP
    second = (t_prev >= LAP) & (t_prev < 2 * LAP)
    assert (u[first] == [5.3, 4.7]).all() and (u[second] == [4.7, 5.3]).all()
    assert (u[~first & ~second] == [5.3, 4.7]).all()
    assert int(np.argmax(~first)) == math.ceil(LAP / sc.dt)  # step 316 is the first changed
    # a segment may change one input: the other keeps its value
    raw = figure_eight()
    raw["control"]["segments"] = [{"t": 1.0, "u_l": 5.0}]  # type: ignore[index]
    u2 = run(from_dict(raw)).u
    assert (u2[~np.isnan(u2[:, 0])][-1] == [5.3, 5.0]).all()


def test_a_driven_session_replays_byte_for_byte(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    session = LiveSession(load("q2b", seed=5))
    for k in range(240):
        turn = 0.3 if (k // 60) % 2 else -0.2
        session.step(5.0 + turn, 5.0 - turn + (0.25 if k > 200 else 0.0))
    rec = session.record()
    write_run(rec, tmp_path / "drive")
    scenario_toml = (tmp_path / "drive" / "scenario.toml").read_text()
    assert "[[control.segments]]" in scenario_toml
    assert (
        cli("run", str(tmp_path / "drive" / "scenario.toml"), "--out", str(tmp_path / "r")).code
        == 0
    )
    for name in ("steps.csv", "summary.json", "scenario.toml"):
        assert (tmp_path / "r" / name).read_bytes() == (tmp_path / "drive" / name).read_bytes()


def test_a_schedule_and_a_map_round_trip_through_the_resolved_toml() -> None:
    sc = from_dict(figure_eight())
    import tomllib

    again = from_dict(tomllib.loads(dumps(sc)))
    assert again == sc


def test_monte_carlo_over_a_map_batches_and_counts_unseen_slots_as_none() -> None:
    sc = from_dict(figure_eight())
    res = monte_carlo(sc, runs=4, seed=1)
    assert res.engine == "numpy"  # a range/bearing map runs in the EKF batch
    a = res.arrays
    rec = run(sc.with_seed(int(a["seeds"][0])))
    # every slot is a (k, landmark) pair; a landmark out of view in every run has none
    assert len(a["update_k"]) == (sc.steps // 5) * len(MAP)
    # each slot's count of runs is the runs that updated on that landmark at that step,
    # counted here from the four runs' own records
    seen: dict[tuple[int, int], int] = {}
    for s in a["seeds"].tolist():
        one = run(sc.with_seed(int(s)))
        for u in one.updates().tolist():
            if np.isfinite(one.nis[u]):
                key = (int(one.k[u]), int(one.landmark[u]))
                seen[key] = seen.get(key, 0) + 1
    want = [seen.get((int(k), i % len(MAP)), 0) for i, k in enumerate(a["update_k"])]
    np.testing.assert_array_equal(a["anis_runs"], want)
    assert (a["anis_runs"] == 0).any() and (a["anis_runs"] == 4).any()
    assert np.isfinite(a["run_mean_nees"]).all()
    assert a["run_mean_nis"][0] == pytest.approx(np.nanmean(rec.nis[rec.updates()]), rel=1e-12)


@pytest.mark.parametrize(
    ("change", "field", "expected"),
    [
        ({"landmarks": []}, "sensors[0].landmarks", "a non-empty list of [x, y] pairs"),
        ({"landmarks": [[1.0, 2.0], [3.0]]}, "sensors[0].landmarks[1]", "2"),
        ({"landmarks": [1.0, 2.0]}, "sensors[0].landmarks[0]", ""),
        ({"max_range": 0.0}, "sensors[0].max_range", "positive"),
        ({"max_range": -3}, "sensors[0].max_range", "positive"),
        ({"landmark": [1.0, 1.0]}, "sensors[0]", "both"),
        ({"gate": 0.0}, "sensors[0].gate", "a probability between 0 and 1"),
        ({"gate": -0.5}, "sensors[0].gate", "a probability between 0 and 1"),
        ({"gate": 1.0}, "sensors[0].gate", "a probability between 0 and 1"),
        ({"bias": 1.0}, "sensors[0].bias", "unknown key"),  # a range_bearing sensor
    ],
)
def test_bad_maps_are_refused_by_field(
    change: dict[str, object], field: str, expected: str
) -> None:
    with pytest.raises(ScenarioError) as info:
        from_dict(figure_eight(**change))
    assert field in str(info.value) and expected in str(info.value)


@pytest.mark.parametrize(
    ("segments", "field"),
    [
        ([{"t": 5.0, "u_r": 1.0}, {"t": 4.0, "u_r": 2.0}], "control.segments[1].t"),
        ([{"t": -1.0, "u_r": 1.0}], "control.segments[0].t"),
        ([{"t": 1.0}], "control.segments[0]"),
        ([{"t": 1.0, "u_x": 1.0}], "control.segments[0].u_x"),
    ],
)
def test_bad_segments_are_refused_by_field(segments: list[object], field: str) -> None:
    raw = figure_eight()
    raw["control"]["segments"] = segments  # type: ignore[index]
    with pytest.raises(ScenarioError) as info:
        from_dict(raw)
    assert field in str(info.value)


def test_bad_map_from_the_command_line_is_one_line_exit_2(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    raw = figure_eight(max_range=-1.0)
    from beliefsim.scenarios import toml_out

    path = tmp_path / "bad.toml"
    path.write_text(toml_out.dumps(raw))
    r = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert r.code == 2
    assert len(r.err.strip().splitlines()) == 1 and "max_range" in r.err
    assert not (tmp_path / "out").exists()


def test_a_long_schedule_from_a_csv_equals_the_same_segments_inline(tmp_path: Path) -> None:
    import tomllib

    from beliefsim.scenarios import toml_out

    raw = figure_eight()
    segs = raw["control"].pop("segments")  # type: ignore[union-attr]
    lines = ["t,u_r,u_l"] + [f"{g['t']!r},{g['u_r']!r},{g['u_l']!r}" for g in segs]
    (tmp_path / "schedule.csv").write_text("\n".join(lines) + "\n")
    raw["control"]["segments_file"] = "schedule.csv"  # type: ignore[index]
    (tmp_path / "s.toml").write_text(toml_out.dumps(raw))
    from_csv = load(str(tmp_path / "s.toml"))
    inline = from_dict(figure_eight())
    assert from_csv.segments == inline.segments
    np.testing.assert_array_equal(run(from_csv).mean, run(inline).mean)
    # the resolved scenario holds the segments inline: a record reruns without the file
    assert "segments_file" not in dumps(from_csv)
    assert from_dict(tomllib.loads(dumps(from_csv))).segments == inline.segments
    lines[2] = "1.0,5.0,5.0"  # before the previous row's time
    (tmp_path / "schedule.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(Exception, match=r"schedule.csv: line 3, column 1 \(t\)"):
        load(str(tmp_path / "s.toml"))


#: runs of the batch-against-run-by-run checks: each run is compared on its own, so 24
#: (a partial statistics block, as most batches end) show as much as 64 did, at a third
#: of the one-run reference's time
RUNS_EQUAL = 24


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
def test_a_schedule_runs_batched_on_numpy_equal_to_run_by_run(filt: str) -> None:
    from beliefsim.engine.driver import resolve_engine

    raw = figure_eight()
    raw["sensors"] = read_preset("q2b")["sensors"]  # one landmark: the batch's layout
    raw["filter"] = {"type": filt}
    sc = from_dict(raw)
    assert resolve_engine("auto", sc, runs=RUNS_EQUAL) == "numpy"
    batched = monte_carlo(sc, runs=RUNS_EQUAL, seed=3, engine="numpy").arrays
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import run_seeds

    ref = run_chunk_onerun(sc, run_seeds(3, RUNS_EQUAL))
    np.testing.assert_allclose(batched["run_mean_nees"], ref.run_mean_nees, rtol=1e-9)
    np.testing.assert_allclose(batched["run_rmse_position"], ref.run_rmse_position, rtol=1e-9)
    if filt == "ukf":  # the compiled path runs the KF/EKF only
        with pytest.raises(Exception, match="--engine numba"):
            resolve_engine("numba", sc)
    elif resolve_engine("auto", sc) == "numba":  # numba installed: schedules compile too
        compiled = monte_carlo(sc, runs=RUNS_EQUAL, seed=3, engine="numba").arrays
        for key in ("run_mean_nees", "run_mean_nis", "run_rmse_position"):
            np.testing.assert_allclose(compiled[key], batched[key], rtol=1e-10, err_msg=key)


@pytest.mark.parametrize("max_range", [None, 4.0])
def test_a_map_runs_batched_on_numpy_equal_to_run_by_run(max_range: float | None) -> None:
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import resolve_engine, run_seeds

    raw = figure_eight()
    if max_range is None:
        raw["sensors"][0].pop("max_range")  # type: ignore[index]
    sc = from_dict(raw)
    assert resolve_engine("auto", sc, runs=RUNS_EQUAL) == "numpy"
    got = monte_carlo(sc, runs=RUNS_EQUAL, seed=3, engine="numpy").arrays
    ref = run_chunk_onerun(sc, run_seeds(3, RUNS_EQUAL))
    for key in ("run_mean_nees", "run_mean_nis", "run_rmse_position", "run_rmse_heading"):
        np.testing.assert_allclose(got[key], getattr(ref, key), rtol=1e-9, err_msg=key)
    np.testing.assert_array_equal(got["run_skipped"], ref.run_skipped)
    np.testing.assert_array_equal(got["anis_runs"], ref.nis_count.sum(axis=0))
    np.testing.assert_allclose(got["anis"][got["anis_runs"] > 0],
                               (ref.nis_sum.sum(axis=0) / np.maximum(ref.nis_count.sum(axis=0), 1))
                               [got["anis_runs"] > 0], rtol=1e-9)  # fmt: skip
