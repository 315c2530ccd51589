"""Unknown correspondences and imperfect sensors (SPEC, "Build the map"; decision 0022).

The searches are checked against what the test computes on its own: nearest
neighbour against a Mahalanobis table written out by hand, JCBB against a brute-force
search over every hypothesis with the test's own joint distance, the joint distance
against the stacked formula. The simulated sensor's detection and clutter rates are
checked against their settings with tolerances from their binomial and Poisson
variances; a run of the preset slam-clutter is scored against its truth.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from beliefsim.filters.association import Joint, individual, jcbb, nearest
from beliefsim.record.reader import load_run
from beliefsim.scenarios import from_dict, read_preset
from beliefsim.sim.runner import run
from beliefsim.sim.truth import simulate
from conftest import assert_refused

# -- the searches


def test_individual_distance_is_the_mahalanobis_distance() -> None:
    nu = np.array([[[1.0, 0.5], [0.2, -0.1]]])  # one measurement, two candidates
    S = np.array([[[2.0, 0.5], [0.5, 1.0]], [[0.5, 0.0], [0.0, 0.25]]])
    # by hand: [1, 0.5] S0^-1 [1, 0.5]; S0^-1 = [[1, -0.5], [-0.5, 2]] / 1.75
    d0 = (1.0 * 1.0 - 2 * 0.5 * 1.0 * 0.5 + 2.0 * 0.25) / 1.75
    d1 = 0.2**2 / 0.5 + 0.1**2 / 0.25
    assert individual(nu, S)[0] == pytest.approx([d0, d1], rel=1e-12)


def test_nearest_takes_pairs_in_order_of_distance_one_per_landmark() -> None:
    d2 = np.array(
        [
            [1.0, 4.0, 20.0],  # measurement 0: nearest landmark 0
            [0.5, 3.0, 20.0],  # measurement 1: nearer to landmark 0 than measurement 0 is
            [30.0, 30.0, 30.0],  # measurement 2: fits nothing within the gate
            [9.0, 2.5, 8.0],  # measurement 3: landmark 1 is its nearest
        ]
    )
    bound = chi2.ppf(0.99, 2)  # 9.21
    # pairs by distance: (1,0) 0.5, (0,0) 1.0 taken, (3,1) 2.5, (1,1) 3.0 taken,
    # (0,1) 4.0 taken, (3,2) 8.0 taken, (0,2) over the gate: measurement 0 gets none
    assert nearest(d2, bound).tolist() == [-1, 0, -1, 1]
    assert nearest(d2, 0.4).tolist() == [-1, -1, -1, -1]
    assert nearest(np.zeros((2, 0)), bound).tolist() == [-1, -1]


def _random_case(rng: np.random.Generator, M: int, C: int) -> Joint:
    """Measurements near some of C landmarks in a small state: robot (3) + 2 per landmark."""
    n = 3 + 2 * C
    A = rng.normal(size=(n, n)) * 0.3
    P = A @ A.T + 0.05 * np.eye(n)
    R = np.diag([0.05, 0.02])
    H = [rng.normal(size=(2, 5)) * 0.5 for _ in range(C)]
    cols = [np.r_[0:3, 3 + 2 * c : 5 + 2 * c].astype(np.intp) for c in range(C)]
    nu = rng.normal(size=(M, C, 2)) * rng.choice([0.3, 3.0], size=(M, C, 1))
    return Joint(nu, H, cols, P, R)


def _joint_by_formula(case: Joint, pairs: list[tuple[int, int]]) -> float:
    """The test's own joint distance: the full-state H of each pair stacked."""
    n = case.P.shape[0]
    rows, nus = [], []
    for i, c in pairs:
        full = np.zeros((2, n))
        full[:, case.cols[c]] = case.H[c]
        rows.append(full)
        nus.append(case.nu[i, c])
    H = np.vstack(rows)
    S = H @ case.P @ H.T + np.kron(np.eye(len(pairs)), case.R)
    v = np.concatenate(nus)
    return float(v @ np.linalg.inv(S) @ v)


def _brute_force(d2: np.ndarray, gate: float, case: Joint) -> list[int]:
    """Every hypothesis (a candidate within the individual gate or none per measurement,
    no candidate twice) whose joint distance passes its gate: the most pairs, then the
    smallest joint distance."""
    M, C = d2.shape
    bound1 = chi2.ppf(gate, 2)
    options = [[-1] + [c for c in range(C) if d2[i, c] <= bound1] for i in range(M)]
    best, best_key = [-1] * M, (0, 0.0)
    for hyp in itertools.product(*options):
        used = [c for c in hyp if c >= 0]
        if len(used) != len(set(used)):
            continue
        pairs = [(i, c) for i, c in enumerate(hyp) if c >= 0]
        dist2 = _joint_by_formula(case, pairs) if pairs else 0.0
        if pairs and dist2 > chi2.ppf(gate, 2 * len(pairs)):
            continue
        key = (len(pairs), -dist2)
        if key > best_key or (key == best_key and not pairs):
            best, best_key = list(hyp), key
    return best


def test_the_joint_distance_is_the_stacked_formula() -> None:
    case = _random_case(np.random.default_rng(3), 3, 4)
    for pairs in ([(0, 1)], [(0, 1), (2, 3)], [(0, 0), (1, 2), (2, 3)]):
        assert case(pairs) == pytest.approx(_joint_by_formula(case, pairs), rel=1e-9)


@pytest.mark.parametrize("seed", range(40))
def test_jcbb_finds_what_a_brute_force_search_finds(seed: int) -> None:
    rng = np.random.default_rng(seed)
    M, C = int(rng.integers(1, 5)), int(rng.integers(1, 5))
    case = _random_case(rng, M, C)
    S = np.array([case.H[c] @ case.P[np.ix_(case.cols[c], case.cols[c])] @ case.H[c].T
                  + case.R for c in range(C)])  # fmt: skip
    d2 = individual(case.nu, S)
    got = jcbb(d2, 0.99, 2, case).tolist()
    want = _brute_force(d2, 0.99, case)
    pairs_got = [(i, c) for i, c in enumerate(got) if c >= 0]
    pairs_want = [(i, c) for i, c in enumerate(want) if c >= 0]
    assert len(pairs_got) == len(pairs_want)
    if pairs_want:  # equal pairs and an equal joint distance (ties are measure-zero)
        assert case(pairs_got) == pytest.approx(_joint_by_formula(case, pairs_want), rel=1e-9)
        assert got == want


def test_jcbb_refuses_what_is_individually_but_not_jointly_compatible() -> None:
    """Two measurements each fit both landmarks alone; the robot's error is shared, so
    crossed pairs (each measurement offset the other way) fail jointly."""
    P = np.diag([1.0, 1.0, 0.0, 1e-6, 1e-6, 1e-6, 1e-6])  # a well-known map, an unsure robot
    H = [np.hstack([-np.eye(2), np.zeros((2, 1)), np.eye(2)]) for _ in range(2)]
    cols = [np.array([0, 1, 2, 3, 4]), np.array([0, 1, 2, 5, 6])]
    R = 0.01 * np.eye(2)
    # landmark 1 is 2 m east of landmark 0; both are seen with the robot's estimate off by
    # the same 1 m: paired right, both innovations are (1, 0); crossed, (-1, 0) and
    # (3, 0), each within the gate alone, 4 m apart where the noise allows 0.14 m
    nu = np.array([[[1.0, 0.0], [-1.0, 0.0]], [[3.0, 0.0], [1.0, 0.0]]])
    case = Joint(nu, H, cols, P, R)
    S = np.array([H[c] @ P[np.ix_(cols[c], cols[c])] @ H[c].T + R for c in range(2)])
    d2 = individual(nu, S)
    assert (d2 <= chi2.ppf(0.99, 2)).all()  # every pair fits alone
    assert jcbb(d2, 0.99, 2, case).tolist() == [0, 1]
    assert _joint_by_formula(case, [(0, 1), (1, 0)]) > chi2.ppf(0.99, 4)


# -- imperfect simulated sensors


def _world(**sensor: object) -> dict[str, object]:
    raw = read_preset("slam-clutter")
    raw["sensors"][0] |= sensor  # type: ignore[index]
    if sensor.get("association") == "known":  # the search's settings go with the search
        for key in ("association_gate", "confirm_sightings", "confirm_within"):
            del raw["sensors"][0][key]  # type: ignore[index]
    return raw


def test_detection_and_clutter_rates_match_their_settings() -> None:
    raw = _world(detection=0.7, clutter=2.5, max_range=50.0)  # every landmark in range
    raw["steps"] = 4000
    sc = from_dict(raw)
    sim = simulate(sc)
    track = sim.sensors[0]
    reports = sc.steps // sc.sensors[0].every
    L = len(sc.sensors[0].landmarks)
    real = int(np.sum(track.landmark >= 0))
    p = 0.7  # binomial: real ~ B(reports * L, p)
    n = reports * L
    assert abs(real - n * p) < 4 * math.sqrt(n * p * (1 - p)), (real, n * p)
    false = int(np.sum(track.landmark < 0))  # Poisson: mean reports * 2.5, same variance
    assert abs(false - reports * 2.5) < 4 * math.sqrt(reports * 2.5), (false, reports * 2.5)
    fake = track.z[track.landmark < 0]
    assert (fake[:, 0] >= 0).all() and (fake[:, 0] <= 50.0).all()
    assert (np.abs(fake[:, 1]) <= math.pi).all()
    # uniform over the field: the mean range is half of it, within 4 standard errors
    assert abs(fake[:, 0].mean() - 25.0) < 4 * 50.0 / math.sqrt(12 * len(fake))


def test_one_landmarks_draws_do_not_depend_on_the_clutter_or_the_detections() -> None:
    clean = simulate(from_dict(_world(detection=1.0, clutter=0.0, association="known")))
    noisy = simulate(from_dict(_world()))
    a, b = clean.sensors[0], noisy.sensors[0]
    # every real measurement of the imperfect sensor is the perfect sensor's, unchanged
    key_a = {(int(k), int(lm)): z for k, lm, z in zip(a.steps, a.landmark, a.z, strict=True)}
    real = b.landmark >= 0
    assert real.sum() < len(a.steps)  # some were missed
    for k, lm, z in zip(b.steps[real], b.landmark[real], b.z[real], strict=True):
        assert np.array_equal(key_a[(int(k), int(lm))], z)
    np.testing.assert_array_equal(clean.states, noisy.states)
    # the detections do not depend on the clutter: the same landmarks seen without it
    thin = simulate(from_dict(_world(clutter=0.0)))
    c = thin.sensors[0]
    assert list(zip(c.steps.tolist(), c.landmark.tolist(), strict=True)) == list(
        zip(b.steps[real].tolist(), b.landmark[real].tolist(), strict=True)
    )


def test_field_of_view_hides_what_is_behind() -> None:
    sc = from_dict(_world(field_of_view=[-0.5, 0.5], clutter=0.0, detection=1.0,
                          association="known"))  # fmt: skip
    sim = simulate(sc)
    t = sim.sensors[0]
    assert np.all(np.abs(t.z[:, 1]) <= 0.5 + 5 * math.sqrt(0.0003))  # the bearing's noise
    full = simulate(from_dict(_world(clutter=0.0, detection=1.0, association="known")))
    assert 0 < len(t.steps) < len(full.sensors[0].steps)


# -- a run scored against its truth


@pytest.fixture(scope="module")
def clutter_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from beliefsim.cli import main

    out = tmp_path_factory.mktemp("assoc") / "run"
    assert main(["run", "slam-clutter", "--seed", "2", "--out", str(out)]) == 0
    return out


def test_the_counts_add_up_and_meet_the_target(clutter_run: Path) -> None:
    s = json.loads((clutter_run / "summary.json").read_text())
    a = s["association"]
    rows = list(csv.DictReader(io.StringIO((clutter_run / "steps.csv").read_text())))
    measured = [r for r in rows if r["event"] not in ("init", "predict")]
    assert a["measurements"] == len(measured)
    assert a["clutter"] == sum(r["true_landmark"] == "" for r in measured)
    real = a["measurements"] - a["clutter"]
    assert a["correct"] + a["wrong"] + a["missed"] >= real  # wrong also counts clutter
    # the target: 98% of the real measurements associated right
    assert a["correct"] / real >= 0.98, a
    assert a["duplicates"] == 0 and a["new_from_clutter"] <= 1, a
    assert 18 <= s["landmarks_estimated"] <= 21
    # a rejected measurement has no landmark; an update has the filter's id
    assert all(r["landmark"] == "" for r in measured if r["event"] == "rejected")
    assert all(r["landmark"] != "" for r in measured if r["event"] in ("update", "new_landmark"))


def test_map_csv_matches_landmarks_to_the_truth_within_3_sigma(clutter_run: Path) -> None:
    raw = read_preset("slam-clutter")
    truth = np.array(raw["sensors"][0]["landmarks"])  # type: ignore[index]
    table = list(csv.DictReader(io.StringIO((clutter_run / "map.csv").read_text())))
    matched = [r for r in table if r["true_landmark"] != ""]
    assert len({r["true_landmark"] for r in matched}) == len(matched)  # one to one
    for r in matched:
        d = truth[int(r["true_landmark"])] - [float(r["x"]), float(r["y"])]
        P = np.array([[float(r["P_x_x"]), float(r["P_x_y"])],
                      [float(r["P_x_y"]), float(r["P_y_y"])]])  # fmt: skip
        assert d @ np.linalg.solve(P, d) <= chi2.ppf(0.9973002, 2)
    s = json.loads((clutter_run / "summary.json").read_text())
    e = [truth[int(r["true_landmark"])] - [float(r["x"]), float(r["y"])] for r in matched]
    assert s["map_rmse_m"] == pytest.approx(math.sqrt(np.mean(np.sum(np.square(e), axis=1))))


def test_the_record_reruns_to_its_bytes_and_reads_back(clutter_run: Path, tmp_path: Path) -> None:
    from beliefsim.cli import main
    from beliefsim.record.maps import map_csv, map_trace_csv

    again = tmp_path / "again"
    assert main(["run", str(clutter_run), "--out", str(again)]) == 0
    for p in sorted(clutter_run.iterdir()):
        assert (again / p.name).read_bytes() == p.read_bytes(), p.name
    rec = load_run(clutter_run)
    assert map_csv(rec) == (clutter_run / "map.csv").read_text()
    assert map_trace_csv(rec) == (clutter_run / "map_trace.csv").read_text()
    assert rec.slam is not None and rec.slam.stands_for is not None


def test_nearest_and_jcbb_agree_where_the_reports_are_clear() -> None:
    """Without clutter and with every landmark seen, the two searches pair alike but for
    the odd measurement that fits alone and not with the rest of its report."""
    raw = _world(clutter=0.0, detection=1.0, association="nearest")
    raw["steps"] = 400
    a = run(from_dict(raw))
    raw["sensors"][0]["association"] = "jcbb"  # type: ignore[index]
    b = run(from_dict(raw))
    measured = a.event >= 2
    assert np.sum(a.landmark[measured] != b.landmark[measured]) <= measured.sum() / 200


@pytest.mark.parametrize(
    ("sensor", "field", "says"),
    [
        ({"association": "nn"}, "sensors[0].association", "known, nearest, jcbb"),
        ({"association": "known"}, "sensors[0].clutter", "nearest"),
        ({"clutter": -1.0}, "sensors[0].clutter", "[0, 1000]"),
        ({"detection": 0.0}, "sensors[0].detection", "(0, 1]"),
        ({"field_of_view": [1.0, -1.0]}, "sensors[0].field_of_view", "lo < hi"),
        ({"association_gate": 1.5}, "sensors[0].association_gate", "probability"),
        ({"new_landmark_gate": 0.9}, "sensors[0].new_landmark_gate", "association_gate"),
        ({"confirm_sightings": 0}, "sensors[0].confirm_sightings", "positive integer"),
        ({"confirm_within": 2}, "sensors[0].confirm_within", "confirm_sightings"),
    ],
)  # fmt: skip
def test_bad_association_settings_are_one_line(sensor, field, says, cli, tmp_path) -> None:
    from beliefsim.scenarios import toml_out

    path = tmp_path / "bad.toml"
    path.write_text(toml_out.dumps(_world(**sensor)))
    res = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert_refused(res, field, says, tmp_path / "out")


def test_a_range_sensor_cannot_tell_landmarks_apart(cli, tmp_path) -> None:
    from beliefsim.scenarios import toml_out

    raw = _world(type="range", noise_cov=[[0.01]], clutter=0.0)
    path = tmp_path / "bad.toml"
    path.write_text(toml_out.dumps(raw))
    res = cli("validate", str(path))
    assert res.code == 2 and "sensors[0].association" in res.err and "range_bearing" in res.err


def _localisation(association: str, **sensor: object) -> dict[str, object]:
    """slam-clutter's world with the map given: localisation with unlabelled landmarks."""
    raw = _world(association=association, **sensor)
    s = raw["sensors"][0]  # type: ignore[index]
    del s["estimate_landmarks"]
    for key in ("confirm_sightings", "confirm_within"):
        s.pop(key, None)
    raw["initial"]["cov"] = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.001]]  # type: ignore[index]
    raw["filter"] = {"type": "ekf"}
    return raw


@pytest.mark.parametrize("kind", ["ekf", "ukf", "pf"])
def test_localisation_with_unlabelled_landmarks_and_clutter(kind: str) -> None:
    raw = _localisation("jcbb")
    raw["steps"] = 800
    raw["filter"] = {"type": kind} | ({"particles": 500} if kind == "pf" else {})
    rec = run(from_dict(raw))
    from beliefsim.record.summary import summarize

    s = summarize(rec)
    a = s["association"]
    real = a["measurements"] - a["clutter"]
    assert a["correct"] / real >= 0.98, a
    assert a["wrong"] <= 2 and a["duplicates"] == 0 and a["new_from_clutter"] == 0
    assert a["clutter_rejected"] >= a["clutter"] - 2
    # the same world labelled, without clutter: the filter's estimate is as good
    known = _localisation("known", clutter=0.0)
    known["steps"], known["filter"] = raw["steps"], raw["filter"]
    base = summarize(run(from_dict(known)))
    assert s["rmse_position_m"] < 1.3 * base["rmse_position_m"] + 0.02, (s, base)
    # the ids are the map's own: a paired update's landmark is the truth's
    assert rec.true_landmark is not None
    ok = (rec.event == 2) & (rec.true_landmark >= 0)
    assert np.mean(rec.landmark[ok] == rec.true_landmark[ok]) >= 0.99


def test_a_localisation_record_reruns_to_its_bytes(cli, tmp_path: Path) -> None:
    from beliefsim.scenarios import toml_out

    raw = _localisation("nearest")
    raw["steps"] = 300
    path = tmp_path / "loc.toml"
    path.write_text(toml_out.dumps(raw))
    out, again = tmp_path / "loc", tmp_path / "again"
    assert cli("run", str(path), "--out", str(out)).code == 0
    head = (out / "steps.csv").read_text().splitlines()[0].split(",")
    assert head[3:6] == ["sensor", "landmark", "true_landmark"]
    assert cli("run", str(out), "--out", str(again)).code == 0
    for p in sorted(out.iterdir()):
        assert (again / p.name).read_bytes() == p.read_bytes(), p.name
    assert "association" in json.loads((out / "summary.json").read_text())


def test_a_sweep_of_the_gate_reports_the_associations(cli, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    res = cli("sweep", "slam-clutter", "--grid", "sensors[0].association_gate=0.99,0.999",
              "--runs", "2", "--set", "steps=400", "--out", str(out))  # fmt: skip
    assert res.code == 0, res.err
    assert "paired right" in res.out
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert len(rows) == 2
    for r in rows:
        assert 0.9 <= float(r["association_fraction_correct"]) <= 1.0
        assert r["association_duplicates"].isdigit()


#: a seed of slam-clutter whose loop closes on the wrong landmarks (its robot drifts
#: metres before it sees its first landmarks again): the views must show it
CLOSES_WRONG = 1324431917831166204


def test_the_views_show_wrong_pairs_and_clutter() -> None:
    from beliefsim.record.summary import summarize
    from beliefsim.viz.plots import trajectory_figure

    raw = read_preset("slam-clutter")
    raw["seed"] = CLOSES_WRONG
    rec = run(from_dict(raw))
    a = summarize(rec)["association"]
    assert a["wrong"] > 50 and a["duplicates"] > 0  # the failure this seed shows
    fig = trajectory_figure([("ekf", rec)])
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert f"paired with the wrong landmark: {a['wrong']}" in texts
    assert f"false reports (clutter): {a['clutter']}, {a['clutter_rejected']} rejected" in texts
    pytest.importorskip("pygame")
    from beliefsim.viz.scene import Scene

    scene = Scene([("ekf", rec)], interactive=False)
    assert scene.tally_line(len(rec.k) - 1) == (
        f"paired right {a['correct']}, wrong {a['wrong']}, missed {a['missed']};  "
        f"false reports {a['clutter']}, {a['clutter_rejected']} rejected"
    )
