"""Victoria Park (gtsam's pose-graph text format): the import, byte for byte and field by
field, its bad files, and EKF-SLAM on a stretch of the real log.

Oracles: the committed conversion of the committed file; the numbers of a small file
worked out here (ranges, bearings, the chain's indices, the noise as gtsam's load2D reads
it); a full least-squares solution of the same stretch, a GTSAM factor graph built in
this file from the raw lines (sharing nothing with beliefsim's models or smoother).
"""

from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.sim.runner import run
from conftest import assert_refused

ROOT = Path(__file__).resolve().parents[1]
VP = ROOT / "examples" / "victoria-park"
FILES = ("scenario.toml", "hidden-ids.toml", "controls.csv", "measurements.csv")

SMALL = """\
ODOMETRY 0 1 0.5 0.01 0.02 0.0001 0 0 4e-06 0 4e-06
LANDMARK 1 7 3.0 4.0 0.4 0 0.4
ODOMETRY 1 2 0.5 -0.01 -0.01 0.0001 0 0 4e-06 0 4e-06
LANDMARK 2 3 10.0 0.0 0.4 0 0.4
LANDMARK 2 7 2.5 -4.0 0.4 0 0.4
ODOMETRY 2 4 0.6 0.0 0.0 0.0001 0 0 4e-06 0 4e-06
ODOMETRY 4 5 0.6 0.0 0.1 0.0001 0 0 4e-06 0 4e-06
LANDMARK 5 3 9.0 -1.0 0.4 0 0.4
"""


def test_import_reproduces_the_committed_conversion(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "vp"
    r = cli("import", "victoria", str(VP / "victoria_park.txt"), "--out", str(out))
    assert r.code == 0, r.err
    assert "hidden-ids.toml" in r.out
    for name in FILES:
        assert (out / name).read_bytes() == (VP / "data" / name).read_bytes(), name
    rows = (out / "measurements.csv").read_text().splitlines()
    assert len(rows) == 1 + 3640 and len((out / "controls.csv").read_text().splitlines()) == 6969
    labels = [r.split(",")[2] for r in rows[1:]]
    assert len(set(labels)) == 151
    assert sum(1 for v in set(labels) if labels.count(v) == 1) == 28  # sighted once (README)


def test_import_of_a_small_file_field_by_field(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    src = tmp_path / "small.txt"
    src.write_text(SMALL)
    r = cli("import", "victoria", str(src), "--out", str(tmp_path / "out"))
    assert r.code == 0, r.err
    out = tmp_path / "out"
    controls = list(csv.reader((out / "controls.csv").read_text().splitlines()))
    # one row per ODOMETRY line, t the pose's place in the chain: key 4 follows key 2
    # (3 is a landmark's id), so poses 0, 1, 2, 4, 5 are t = 0..4
    assert controls[0] == ["t", "dx", "dy", "dtheta"]
    assert [row[0] for row in controls[1:]] == ["1", "2", "3", "4"]
    assert [float(v) for v in controls[4][1:]] == [0.6, 0.0, 0.1]
    meas = list(csv.reader((out / "measurements.csv").read_text().splitlines()))
    assert meas[0] == ["t", "sensor", "landmark", "range", "bearing"]
    got = [(int(t), int(lm), float(rg), float(b)) for t, _, lm, rg, b in meas[1:]]
    # landmark i is the i-th id sighted: 7 -> 0, 3 -> 1
    want = [(1, 0, 5.0, math.atan2(4.0, 3.0)), (2, 1, 10.0, 0.0),
            (2, 0, math.hypot(2.5, 4.0), math.atan2(-4.0, 2.5)),
            (4, 1, math.hypot(9.0, 1.0), math.atan2(-1.0, 9.0))]  # fmt: skip
    assert [g[:2] for g in got] == [w[:2] for w in want]
    np.testing.assert_allclose([g[2:] for g in got], [w[2:] for w in want], rtol=1e-15)
    doc = tomllib.loads((out / "scenario.toml").read_text())
    # gtsam's load2D: range variance v1, bearing variance v1 / 10; the odometry's
    # covariance as given, its heading variance times the import's heading_scale
    assert doc["sensors"][0]["noise_cov"] == [[0.4, 0.0], [0.0, 0.04]]
    assert doc["motion"] == {
        "type": "se2",
        "noise_cov": [[1e-4, 0.0, 0.0], [0.0, 4e-6, 0.0], [0.0, 0.0, 25 * 4e-6]],
    }
    text = (out / "scenario.toml").read_text()
    assert "#   7, 3\n" in text and "0.01 m, 0.002 m, 0.002 rad" in text
    hidden = tomllib.loads((out / "hidden-ids.toml").read_text())
    assert hidden["sensors"][0]["association"] == "jcbb"
    assert hidden["sensors"][0]["confirm_sightings"] == 1
    # both scenarios load and run (the small file's two sightings of id 7 disagree by
    # metres: with the ids hidden they are two trees)
    assert summarize(run(load(str(out / "scenario.toml"))))["landmarks_estimated"] == 2
    a = summarize(run(load(str(out / "hidden-ids.toml"))))["association"]
    assert a["measurements"] == 4 and a["correct"] + a["wrong"] + a["missed"] == 4
    r = cli("run", str(out / "hidden-ids.toml"), "--out", str(tmp_path / "rec"))
    assert r.code == 0, r.err
    line = next(ln for ln in r.out.splitlines() if "association:" in ln)
    assert "paired right" in line and "false reports" not in line  # the log has no clutter


BAD = {
    "an unknown tag": ("VERTEX 0 0 0 0\n", "small.txt:1: field 1", "ODOMETRY or LANDMARK"),
    "a short line": ("ODOMETRY 0 1 0.5 0.0 0.0 0.0001\n", "small.txt:1: ODOMETRY",
                     "expected 11 fields"),
    "not a number": ("ODOMETRY 0 1 0.5 x 0.0 0.0001 0 0 4e-06 0 4e-06\n", "small.txt:1: field 5",
                     "expected a number"),
    "a broken chain": (SMALL.replace("ODOMETRY 2 4", "ODOMETRY 1 4"), "small.txt:6: field 2",
                       "the chain's last pose 2"),
    "two noises": (SMALL.replace("0.6 0.0 0.1 0.0001", "0.6 0.0 0.1 0.0002"),
                   "small.txt:7: fields 7-12", "the covariance of every other"),
    "a pose not reached": (SMALL.replace("LANDMARK 1 7", "LANDMARK 9 7"), "small.txt:2: field 2",
                           "a pose the odometry has reached"),
    "a landmark on the robot": (SMALL.replace("3.0 4.0", "0 0"), "small.txt:2: fields 4-5",
                                "away from the robot"),
    "an id that is a pose": (SMALL.replace("LANDMARK 2 3", "LANDMARK 2 4"), "small.txt",
                             "landmark id 4 is also a pose key"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_are_one_line_and_write_nothing(tmp_path: Path, cli, case: str) -> None:  # type: ignore[no-untyped-def]
    text, where, says = BAD[case]
    (tmp_path / "small.txt").write_text(text)
    out = tmp_path / "out"
    r = cli("import", "victoria", str(tmp_path / "small.txt"), "--out", str(out))
    assert_refused(r, where, says, out)


def _stretch(tmp_path: Path, poses: int) -> Path:
    """The log's first ``poses`` odometry lines and the sightings among them."""
    keep, n = [], 0
    for line in (VP / "victoria_park.txt").read_text().splitlines():
        if line.startswith("ODOMETRY"):
            n += 1
            if n > poses:
                break
        keep.append(line)
    src = tmp_path / "stretch.txt"
    src.write_text("\n".join(keep) + "\n")
    return src


def _least_squares(src: Path) -> np.ndarray:
    """Each pose's (x, y) in a full least-squares solution of the file, the noise as
    gtsam's load2D reads it, started from dead reckoning (the stretch is short enough
    for that to converge) and solved by Levenberg-Marquardt."""
    gtsam = pytest.importorskip("gtsam")
    from gtsam.symbol_shorthand import L, X

    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    index: dict[int, int] = {}
    ids: dict[int, int] = {}
    pose = gtsam.Pose2()
    for line in src.read_text().splitlines():
        p = line.split()
        if p[0] == "ODOMETRY":
            i, j = int(p[1]), int(p[2])
            if not index:
                index[i] = 0
                init.insert(X(0), pose)
                prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-4, 1e-4, 1e-5]))
                graph.add(gtsam.PriorFactorPose2(X(0), pose, prior))
            d = gtsam.Pose2(float(p[3]), float(p[4]), float(p[5]))
            c = [float(v) for v in p[6:]]
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.sqrt([c[0], c[3], c[5]]))
            index[j] = len(index)
            graph.add(gtsam.BetweenFactorPose2(X(index[i]), X(index[j]), d, noise))
            pose = pose.compose(d)
            init.insert(X(index[j]), pose)
        else:
            i, lm, x, y, v1 = int(p[1]), int(p[2]), float(p[3]), float(p[4]), float(p[5])
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([math.sqrt(v1 / 10), math.sqrt(v1)]))
            if lm not in ids:
                ids[lm] = len(ids)
                init.insert(L(ids[lm]), init.atPose2(X(index[i])).transformFrom(gtsam.Point2(x, y)))
            graph.add(gtsam.BearingRangeFactor2D(X(index[i]), L(ids[lm]),
                                                 gtsam.Rot2(math.atan2(y, x)), math.hypot(x, y),
                                                 noise))  # fmt: skip
    sol = gtsam.LevenbergMarquardtOptimizer(graph, init).optimize()
    return np.array([[sol.atPose2(X(k)).x(), sol.atPose2(X(k)).y()] for k in range(len(index))])


@pytest.fixture(scope="module")
def stretch(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    from beliefsim import victoria
    from beliefsim.record.outputs import IMPORT, write_dir

    tmp = tmp_path_factory.mktemp("vp")
    src = _stretch(tmp, 1500)
    write_dir(tmp / "data", dict(victoria.convert(src)), IMPORT)
    return tmp / "data", _least_squares(src)


def test_known_ids_stay_near_the_least_squares_solution(stretch) -> None:  # type: ignore[no-untyped-def]
    data, ls = stretch
    rec = run(load(str(data)))
    s = summarize(rec)
    assert s["landmarks_estimated"] == len({int(v) for v in rec.true_landmark if v >= 0})
    xy = rec.mean[rec.step_end()][:, :2]
    err = np.linalg.norm(xy - ls, axis=1)
    # the filter sees only the past: it differs most before it closes a loop
    assert np.sqrt((err**2).mean()) < 3.0 and err.max() < 10.0, (err.mean(), err.max())
    assert np.isfinite(rec.nis[np.isfinite(rec.nis)]).all()


def test_hidden_ids_pair_the_sightings_as_their_labels_do(stretch) -> None:  # type: ignore[no-untyped-def]
    data, _ = stretch
    known = run(load(str(data)))
    rec = run(load(str(data / "hidden-ids.toml")))
    a = summarize(rec)["association"]
    assert a["measurements"] == (known.true_landmark >= 0).sum()
    # measured on this stretch: 793 of 894 right, 8 wrong, 93 rejected as ambiguous (with
    # gtsam's bearing sigma of 0.2 rad, two trees a few metres apart both pass the gate),
    # 63 landmarks for 74 trees (neighbours merged at their first sighting)
    assert a["correct"] >= 0.85 * a["measurements"] and a["wrong"] <= 0.02 * a["measurements"], a
    assert a["duplicates"] <= 2, a
    trees = summarize(known)["landmarks_estimated"]
    assert 0.8 * trees <= summarize(rec)["landmarks_estimated"] <= 1.1 * trees
