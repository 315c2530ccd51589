"""`beliefsim import victoria`: a pose graph in gtsam's text format (Victoria Park) as a
beliefsim data run that builds the map.

J. Guivant and E. Nebot, "Optimization of the simultaneous localization and
map-building algorithm for real-time implementation", IEEE Transactions on Robotics and
Automation 17(3), 2001: a car among the trees of Victoria Park, Sydney, its laser
picking out trunks. The file (gtsam's ``victoria_park.txt``, read by its ``load2D``)
has one line per measurement, in order:

  ODOMETRY i j dx dy dtheta c11 c12 c13 c22 c23 c33   the SE(2) motion from pose i to
                                                      pose j in pose i's frame, and its
                                                      covariance's upper triangle
  LANDMARK i l x y v1 v2 v3                           landmark l seen from pose i at
                                                      (x, y) in pose i's frame

Pose keys and landmark ids share one numbering (pose keys skip the landmarks' ids);
there are no timestamps. The import writes the SPEC's data format:

  controls.csv      t, dx, dy, dtheta               one row per ODOMETRY line, t the
                                                    pose's index in the chain (0, 1, ...)
  measurements.csv  t, sensor, landmark, range, bearing
                                                    each sighting as gtsam reads it: range
                                                    sqrt(x^2 + y^2), bearing atan2(y, x);
                                                    landmark i is the i-th tree sighted
  scenario.toml     se2 motion, EKF-SLAM with the sightings' labels (known ids)
  hidden-ids.toml   the same data with the labels hidden (JCBB), scored against them

The noise as gtsam reads it: the odometry's covariance as given (sigmas 0.01 m, 0.002 m,
0.002 rad in Victoria Park), each sighting a range of variance v1 and a bearing of
variance v1 / 10. The defaults below say what is changed (docs/guide/build-the-map.md,
"Victoria Park").
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from beliefsim.errors import BeliefsimError
from beliefsim.scenarios.data import csv_bytes

#: The filter's defaults. The odometry's covariance is the file's, except that its
#: heading variance is multiplied by ``heading_scale``: at a least-squares optimum of
#: these data the heading residuals are several of the file's sigmas (its 0.002 rad per
#: step is too tight; datasets README). Hidden ids: JCBB at the default gates, and every
#: sighting that fits no tree starts one at once (28 trees are sighted only once).
DEFAULTS: dict[str, Any] = {
    "heading_scale": 25.0,
    "initial_sigma": [0.0, 0.0, 0.0],
    "association": "jcbb",
    "confirm_sightings": 1,
    "confirm_within": 1,
}


class ImportError_(BeliefsimError):
    """A line that is not gtsam's ODOMETRY or LANDMARK (file, line and what was wrong)."""


def _fmt(x: float) -> str:
    return repr(float(x))


def _numbers(path: Path, n: int, parts: list[str], tag: str, count: int) -> list[float]:
    if len(parts) != count + 1:
        raise ImportError_(
            f"{path}:{n}: {tag}: expected {count} fields after the tag, got {len(parts) - 1}"
        )
    out = []
    for col, p in enumerate(parts[1:], start=2):
        try:
            v = float(p)
        except ValueError:
            raise ImportError_(f"{path}:{n}: field {col}: expected a number, got {p!r}") from None
        if not math.isfinite(v):
            raise ImportError_(f"{path}:{n}: field {col}: expected a finite number, got {p!r}")
        out.append(v)
    return out


def _key(path: Path, n: int, v: float, col: int) -> int:
    if v != int(v) or v < 0:
        raise ImportError_(f"{path}:{n}: field {col}: expected a key (an integer >= 0), got {v}")
    return int(v)


class Graph:
    """The file read and checked: the pose chain, its increments, the sightings."""

    def __init__(self, path: Path) -> None:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ImportError_(f"{path}: cannot read a text file: {e}") from None
        self.poses: list[int] = []  # pose keys in chain order
        self.steps: list[tuple[float, float, float]] = []
        #: (pose index, landmark id, x, y)
        self.sightings: list[tuple[int, int, float, float]] = []
        odo_cov: tuple[float, ...] | None = None
        self.sight_var: float | None = None
        index: dict[int, int] = {}
        for n, line in enumerate(text.splitlines(), start=1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            if tag == "ODOMETRY":
                v = _numbers(path, n, parts, tag, 11)
                i, j = _key(path, n, v[0], 2), _key(path, n, v[1], 3)
                if not self.poses:
                    self.poses.append(i)
                    index[i] = 0
                if i != self.poses[-1]:
                    raise ImportError_(
                        f"{path}:{n}: field 2: expected the chain's last pose "
                        f"{self.poses[-1]} (odometry from pose to pose, in order), got {i}"
                    )
                if j in index:
                    raise ImportError_(f"{path}:{n}: field 3: expected a new pose, got {j} again")
                cov = tuple(v[5:])
                odo_cov = odo_cov or cov
                if cov != odo_cov:
                    raise ImportError_(
                        f"{path}:{n}: fields 7-12: expected the covariance of every other "
                        f"ODOMETRY line {list(odo_cov)} (one noise for the motion), got "
                        f"{list(cov)}"
                    )
                index[j] = len(self.poses)
                self.poses.append(j)
                self.steps.append((v[2], v[3], v[4]))
            elif tag == "LANDMARK":
                v = _numbers(path, n, parts, tag, 7)
                i, lm = _key(path, n, v[0], 2), _key(path, n, v[1], 3)
                if i not in index:
                    raise ImportError_(
                        f"{path}:{n}: field 2: expected a pose the odometry has reached, got {i}"
                    )
                if v[2] == 0.0 and v[3] == 0.0:
                    raise ImportError_(
                        f"{path}:{n}: fields 4-5: expected a landmark away from the robot, "
                        "got (0, 0)"
                    )
                if self.sight_var is None:
                    self.sight_var = v[4]
                if v[4] != self.sight_var or not v[4] > 0:
                    raise ImportError_(
                        f"{path}:{n}: field 6: expected the variance v1 of every other "
                        f"sighting ({self.sight_var}, > 0), got {v[4]}"
                    )
                self.sightings.append((index[i], lm, v[2], v[3]))
            else:
                raise ImportError_(
                    f"{path}:{n}: field 1: expected ODOMETRY or LANDMARK, got {tag!r}"
                )
        if not self.steps:
            raise ImportError_(f"{path}: expected ODOMETRY lines, got none")
        if not self.sightings:
            raise ImportError_(f"{path}: expected LANDMARK lines, got none")
        clash = sorted({s[1] for s in self.sightings} & set(index))
        if clash:
            raise ImportError_(f"{path}: landmark id {clash[0]} is also a pose key")
        assert odo_cov is not None
        c11, c12, c13, c22, c23, c33 = odo_cov
        self.odometry_cov = [[c11, c12, c13], [c12, c22, c23], [c13, c23, c33]]
        ids: list[int] = []
        for s in self.sightings:
            if s[1] not in ids:
                ids.append(s[1])
        self.landmark_ids = ids


def _wrapped(ids: list[int], per_line: int = 12) -> str:
    rows = [ids[i : i + per_line] for i in range(0, len(ids), per_line)]
    return "".join("#   " + ", ".join(str(v) for v in r) + "\n" for r in rows)


def convert(path: Path, name: str | None = None) -> dict[str, bytes]:
    """The files of the data run of ``path``: two scenarios and their two CSVs."""
    from beliefsim.scenarios import toml_out

    g = Graph(path)
    by_id = {lm: i for i, lm in enumerate(g.landmark_ids)}
    controls = csv_bytes(
        ["t", "dx", "dy", "dtheta"],
        [[str(k + 1), _fmt(dx), _fmt(dy), _fmt(dth)] for k, (dx, dy, dth) in enumerate(g.steps)],
    )
    meas = csv_bytes(
        ["t", "sensor", "landmark", "range", "bearing"],
        [
            [str(k), "0", str(by_id[lm]), _fmt(math.hypot(x, y)), _fmt(math.atan2(y, x))]
            for k, lm, x, y in g.sightings
        ],
    )
    D = DEFAULTS
    label = name or path.stem.replace("_", "-")
    cov = [list(r) for r in g.odometry_cov]
    cov[2][2] *= D["heading_scale"]
    v1 = g.sight_var
    assert v1 is not None
    s0 = D["initial_sigma"]
    sensor: dict[str, Any] = {
        "type": "range_bearing",
        "estimate_landmarks": True,
        "noise_cov": [[v1, 0.0], [0.0, v1 / 10.0]],
    }
    doc: dict[str, Any] = {
        "name": label,
        "description": (
            f"{label} (Guivant and Nebot 2001): {len(g.poses)} poses, {len(g.sightings)} "
            f"sightings of {len(g.landmark_ids)} trees; EKF-SLAM with the sightings' labels"
        ),
        "seed": 0,
        "dt": 1.0,
        "data": {"controls": "controls.csv", "measurements": "measurements.csv"},
        "motion": {"type": "se2", "noise_cov": cov},
        "initial": {
            "t": 0.0,
            "state": [0.0, 0.0, 0.0],
            "cov": [[s0[i] ** 2 if i == j else 0.0 for j in range(3)] for i in range(3)],
        },
        "sensors": [sensor],
        "filter": {"type": "ekf", "jacobians": "first_estimates"},
    }
    hidden = {
        **doc,
        "name": f"{label}-hidden-ids",
        "description": (
            f"{label} with the trees' ids hidden: JCBB pairs each scan's sightings with the "
            "map, scored against the data's own labels"
        ),
        "sensors": [
            sensor
            | {
                "association": D["association"],
                "confirm_sightings": D["confirm_sightings"],
                "confirm_within": D["confirm_within"],
            }
        ],
    }
    sx, sy, st = (math.sqrt(g.odometry_cov[i][i]) for i in range(3))
    header = (
        f"# {label}: imported by `beliefsim import victoria {path.name}`.\n"
        "# J. Guivant and E. Nebot, Optimization of the simultaneous localization and\n"
        "# map-building algorithm for real-time implementation, IEEE Transactions on\n"
        "# Robotics and Automation 17(3), 2001 (Australian Centre for Field Robotics).\n"
        "# t is the pose's index in the odometry chain (the file has no timestamps). The\n"
        f"# file's odometry sigmas are {sx:g} m, {sy:g} m, {st:g} rad; the heading variance\n"
        f"# here is {D['heading_scale']:g} times the file's (too tight for these data).\n"
        f"# Sightings: range sigma sqrt(v1) = {math.sqrt(v1):.4g} m, bearing sigma\n"
        f"# sqrt(v1 / 10) = {math.sqrt(v1 / 10):.4g} rad, as gtsam's load2D reads them.\n"
        f"# Landmark i is the file's landmark id (i-th tree sighted):\n{_wrapped(g.landmark_ids)}"
    )
    return {
        "scenario.toml": (header + toml_out.dumps(doc)).encode("utf-8"),
        "hidden-ids.toml": (header + toml_out.dumps(hidden)).encode("utf-8"),
        "controls.csv": controls,
        "measurements.csv": meas,
    }
