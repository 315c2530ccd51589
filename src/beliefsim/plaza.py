"""`beliefsim import plaza`: a CMU Plaza range-only data set as a beliefsim data run.

Djugash, Hamner, Roth, "Navigating with ranging radios: Five data sets with ground
truth", Journal of Field Robotics 26(9), 2009. The .mat file holds GT (t, x, y,
heading: GPS ground truth), DR (t, distance, heading change: odometry), DRp (the
odometry integrated from the start), TD (t, antenna, beacon id, range) and TL (beacon
id, x, y). The import writes the SPEC's data format:

  controls.csv      t, distance, turn             (DR: odometry as the input)
  measurements.csv  t, sensor, landmark, range    (TD: every beacon a landmark of sensor 0)
  truth.csv         t, x, y, theta                (GT, its heading in the odometry's frame)
  scenario.toml     odometry motion, a range sensor over the beacon map, the EKF

The odometry's frame starts at DRp's first heading (in Plaza2 the GPS heading plus
pi, in Plaza1 the GPS heading itself): the filter starts from the GPS position and
that heading, and uses nothing else from the ground truth. The defaults below were
chosen on Plaza1 and Plaza2 alike (docs/guide/your-own-world.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from beliefsim.angles import wrap
from beliefsim.errors import BeliefsimError
from beliefsim.scenarios.data import csv_bytes

#: The filter's defaults: odometry noise growing with distance and turn, a heading-rate
#: bias of the odometry estimated online (Plaza2's heading drifts about 0.0053 rad/s;
#: standing still, the turn read is that bias's alone), a range bias and a range scale
#: estimated online (the ranges read about 7% long, Plaza1 and Plaza2 alike: a bias alone
#: trades against the beacons' distance), a noise of 1.5 m for the spread of the ranges,
#: and a gate at the 0.999 chi-square quantile against outliers. The same defaults serve
#: both logs, with the beacons given and with them estimated (docs/guide/build-the-map.md,
#: decision 0020).
DEFAULTS: dict[str, Any] = {
    "distance_noise": 0.05,
    "turn_noise": 0.05,
    "turn_per_metre": 0.01,
    "floor": [1e-4, 1e-3],
    "turn_bias_prior": [0.0, 1e-4],
    "turn_bias_walk": 1e-8,
    "turn_bias_still": 0.05,
    "range_sigma": 1.5,
    "bias_prior": [0.0, 4.0],
    "bias_walk": 1e-4,
    "scale_prior": [0.0, 0.01],
    "gate": 0.999,
    "initial_sigma": [0.01, 0.01, 0.01],
}


class ImportError_(BeliefsimError):
    """A file that is not a Plaza .mat (one line naming the file and what is missing)."""


def _fmt(x: float) -> str:
    return repr(float(x))


def read_mat(path: Path) -> dict[str, np.ndarray]:
    """The GT, DR, DRp, TD and TL arrays of a Plaza .mat file, checked."""
    import scipy.io

    try:
        mat = scipy.io.loadmat(str(path))
    except Exception as e:  # scipy's MatReadError and friends: not a .mat we can read
        raise ImportError_(f"{path}: cannot read a MATLAB file: {e}") from None
    shapes = {"GT": 4, "DR": 3, "DRp": 4, "TD": 4, "TL": 3}
    out = {}
    for name, cols in shapes.items():
        a = mat.get(name)
        if not isinstance(a, np.ndarray) or a.ndim != 2 or a.shape[1] != cols or not len(a):
            got = "nothing" if a is None else f"shape {getattr(a, 'shape', '?')}"
            raise ImportError_(f"{path}: {name}: expected an array of {cols} columns, got {got}")
        if not np.isfinite(a).all():
            raise ImportError_(f"{path}: {name}: expected finite numbers, got NaN or inf")
        out[name] = np.asarray(a, dtype=np.float64)
    if len(out["DR"]) + 1 != len(out["GT"]) and len(out["DR"]) != len(out["GT"]):
        raise ImportError_(f"{path}: DR: expected one row per GT interval")
    return out


def convert(path: Path, name: str | None = None) -> dict[str, bytes]:
    """The files of the data run of ``path``: scenario.toml and its three CSVs."""
    from beliefsim.scenarios import toml_out

    m = read_mat(path)
    GT, DR, DRp, TD, TL = m["GT"], m["DR"], m["DRp"], m["TD"], m["TL"]
    t0 = float(GT[0, 0])
    offset = float(DRp[0, 3] - GT[0, 3])  # the odometry frame's heading minus the GPS's
    ids = [int(b) for b in TL[:, 0]]
    by_id = {b: i for i, b in enumerate(ids)}
    unknown = sorted({int(b) for b in TD[:, 2]} - set(ids))
    if unknown:
        raise ImportError_(f"{path}: TD: beacon {unknown[0]} is not in TL (the beacon map)")
    TD = TD[np.argsort(TD[:, 0], kind="stable")]  # Plaza1's ranges are not all in time order
    dr = DR[DR[:, 0] > t0]
    controls = csv_bytes(
        ["t", "distance", "turn"], [[_fmt(t), _fmt(d), _fmt(a)] for t, d, a in dr.tolist()]
    )
    meas = csv_bytes(
        ["t", "sensor", "landmark", "range"],
        [[_fmt(t), "0", str(by_id[int(b)]), _fmt(r)] for t, _, b, r in TD.tolist()],
    )

    truth = csv_bytes(
        ["t", "x", "y", "theta"],
        [[_fmt(t), _fmt(x), _fmt(y), _fmt(wrap(h + offset))] for t, x, y, h in GT.tolist()],
    )
    D = DEFAULTS
    label = name or path.stem.rstrip("_")
    s0 = D["initial_sigma"]
    doc: dict[str, Any] = {
        "name": label,
        "description": (
            f"CMU {label} (Djugash et al. 2009): odometry and ranges to {len(ids)} UWB "
            "beacons, GPS ground truth; EKF with an online range bias and scale, the "
            "odometry's heading-rate bias, and a NIS gate"
        ),
        "seed": 0,
        "data": {
            "controls": "controls.csv",
            "measurements": "measurements.csv",
            "truth": "truth.csv",
        },
        "motion": {
            "type": "odometry",
            "distance_noise": D["distance_noise"],
            "turn_noise": D["turn_noise"],
            "turn_per_metre": D["turn_per_metre"],
            "floor": D["floor"],
            "estimate_turn_bias": True,
            "turn_bias_prior": D["turn_bias_prior"],
            "turn_bias_walk": D["turn_bias_walk"],
            "turn_bias_still": D["turn_bias_still"],
        },
        "initial": {
            "t": t0,
            "state": [float(GT[0, 1]), float(GT[0, 2]), wrap(float(DRp[0, 3]))],
            "cov": [[s0[i] ** 2 if i == j else 0.0 for j in range(3)] for i in range(3)],
        },
        "sensors": [
            {
                "type": "range",
                "landmarks": [[float(x), float(y)] for x, y in TL[:, 1:].tolist()],
                "noise_cov": [[D["range_sigma"] ** 2]],
                "estimate_bias": True,
                "bias_prior": D["bias_prior"],
                "bias_walk": D["bias_walk"],
                "estimate_scale": True,
                "scale_prior": D["scale_prior"],
                "gate": D["gate"],
            }
        ],
        "filter": {"type": "ekf"},
    }
    header = (
        f"# {label}: imported by `beliefsim import plaza {path.name}`.\n"
        "# Djugash, Hamner, Roth: Navigating with ranging radios: Five data sets with\n"
        "# ground truth. Journal of Field Robotics 26(9), 2009 (Carnegie Mellon University).\n"
        f"# Landmark i is beacon id {ids} in TL order.\n"
    )
    return {
        "scenario.toml": (header + toml_out.dumps(doc)).encode("utf-8"),
        "controls.csv": controls,
        "measurements.csv": meas,
        "truth.csv": truth,
    }
