"""RunRecord: the arrays of one run, one entry per event (init, predict, update).

E events; n states; M measurement components over all sensors. Cells that do
not apply (controls on update rows, z/nu/nis on predict rows, NEES where P is
singular) hold NaN in memory and are empty in steps.csv.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import BeliefsimError
from beliefsim.scenarios.values import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Array = NDArray[np.float64]

#: Event codes in ``RunRecord.event``, and their names in steps.csv. ``new_landmark``:
#: the measurement placed a landmark in the state (SLAM); ``deferred``: kept for a
#: landmark not placed yet. Every code from UPDATE on is a measurement's row.
EVENTS = ("init", "predict", "update", "rejected", "new_landmark", "deferred")
INIT, PREDICT, UPDATE, REJECTED, NEW_LANDMARK, DEFERRED = 0, 1, 2, 3, 4, 5


@dataclass(frozen=True, eq=False)
class MapRecord:
    """What a SLAM run adds to its record (SPEC, "Build the map"), over its L landmark
    slots (the truth's map, or the data's labels): per row ``nees_map`` (E,) the NEES of
    the whole state (robot and placed landmarks; NaN without a truth); the map after
    each report (``trace_k`` (T,), means (T, L, 2), covariances (T, L, 2, 2), NaN for a
    landmark not placed yet); per landmark, the row that placed it (``created``, -1:
    never), its updates, and the truth's map (L, 2) where known."""

    nees_map: Array
    trace_k: NDArray[np.int64]
    trace_mean: Array
    trace_cov: Array
    created: NDArray[np.int64]
    updates: NDArray[np.int64]
    truth: Array | None
    #: the full-SLAM smoother's map: means (L, 2), covariances (L, 2, 2), or None
    smoothed: tuple[Array, Array] | None = None
    #: an unknown association: the truth's landmark each of the filter's stands for (L,)
    #: (-1: none; ``truth`` then holds its position, NaN for none); None: slot j is j
    stands_for: NDArray[np.int64] | None = None

    @property
    def mean(self) -> Array:
        """Each landmark's final estimate (L, 2), NaN where never placed."""
        out: Array = self.trace_mean[-1]
        return out

    @property
    def cov(self) -> Array:
        """Each landmark's final covariance (L, 2, 2), NaN where never placed."""
        out: Array = self.trace_cov[-1]
        return out

    @property
    def placed(self) -> NDArray[np.bool_]:
        return self.created >= 0


@dataclass(frozen=True)
class Skip:
    """An update that did not happen, and why (a robot on the landmark, a singular S)."""

    k: int
    sensor: int
    reason: str


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One run: the scenario and its event arrays, and what the commands make of them.

    ``rec.summary`` is summary.json's document; ``rec["est_x"]`` (any steps.csv column)
    an array with one entry per row; ``rec.columns`` all of them; ``rec.to_dataframe()``
    the table as pandas; ``rec.save(dir)`` the run record; ``rec.plot(kind)`` a figure;
    ``rec.animate()`` the animation inline.

    k (E,) step; event (E,) code into EVENTS; sensor (E,) the sensor of an update
    row, -1 elsewhere; landmark (E,) the index in that sensor's landmarks, -1 elsewhere
    (and for a linear sensor); u (E, 2); truth, mean (E, n); cov (E, n, n); z, nu (E, M);
    nis, nees (E,).
    """

    scenario: Scenario
    k: NDArray[np.int64]
    event: NDArray[np.int8]
    sensor: NDArray[np.int64]
    landmark: NDArray[np.int64]
    u: Array
    truth: Array
    mean: Array
    cov: Array
    z: Array
    nu: Array
    nis: Array
    nees: Array
    skipped: tuple[Skip, ...]
    #: what the filter did that changes results without skipping (a PF recovery)
    notes: tuple[Skip, ...] = ()
    #: a particle filter's cloud per event (E, P, n) float32, or None
    particles: NDArray[np.float32] | None = None
    #: the RTS smoother's mean (K + 1, n) and covariance (K + 1, n, n) per step, or None
    smoothed: tuple[Array, Array] | None = None
    #: a data run's time of each event (s); None: a simulated run's k dt
    times: Array | None = None
    #: SLAM: the estimated map (MapRecord), or None
    slam: MapRecord | None = None
    #: SLAM or an unknown association: the truth's (or the data's) landmark of each row's
    #: measurement, -1 where none (clutter, or not a measurement of that sensor)
    true_landmark: NDArray[np.int64] | None = None

    @property
    def t(self) -> Array:
        """Time of each event (s): k dt, or a data run's own times."""
        if self.times is not None:
            return self.times
        return np.asarray(self.k * self.scenario.dt, dtype=np.float64)

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.scenario.state_names

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self.scenario.measurement_names

    def step_end(self) -> NDArray[np.intp]:
        """Indices of the last event of each step k = 0..K: the belief after step k."""
        last = np.flatnonzero(np.diff(self.k, append=self.k[-1] + 1) != 0)
        return last

    def z_of(self, e: int) -> Array:
        """Row e's measurement in its sensor's own components (its columns of z)."""
        return np.asarray(self.z[e, list(self.scenario.measurement_columns(int(self.sensor[e])))])

    def nu_of(self, e: int) -> Array:
        """Row e's innovation in its sensor's own components."""
        return np.asarray(self.nu[e, list(self.scenario.measurement_columns(int(self.sensor[e])))])

    def updates(self) -> NDArray[np.intp]:
        """Indices of the update rows."""
        return np.flatnonzero(self.event == UPDATE)

    @property
    def summary(self) -> dict[str, Any]:
        """summary.json's document (RMSE, mean NEES and NIS, covariance change, ...)."""
        from beliefsim.record.summary import summarize

        return summarize(self)

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Every steps.csv column as an array (NaN where the file has an empty cell)."""
        from beliefsim.record.schema import columns as names
        from beliefsim.record.schema import cov_pairs

        sc = self.scenario
        out: dict[str, np.ndarray] = {
            "k": self.k,
            "t": self.t,
            "event": np.array([EVENTS[e] for e in self.event.tolist()]),
        }
        if sc.labelled:
            out["sensor"], out["landmark"] = self.sensor, self.landmark
        for i, u in enumerate(sc.input_names):
            out[u] = self.u[:, i]
        s = self.state_names
        for i, x in enumerate(s):
            out[f"true_{x}"] = self.truth[:, i]
        for i, x in enumerate(s):
            out[f"est_{x}"] = self.mean[:, i]
        for a, b in cov_pairs(len(s)):
            out[f"P_{s[a]}_{s[b]}"] = self.cov[:, a, b]
        for i, m in enumerate(self.measurement_names):
            out[f"z_{m}"] = self.z[:, i]
        for i, m in enumerate(self.measurement_names):
            out[f"nu_{m}"] = self.nu[:, i]
        out["nis"], out["nees"] = self.nis, self.nees
        assert list(out) == names(s, self.measurement_names, sc.labelled, sc.input_names)
        return out

    def __getitem__(self, column: str) -> np.ndarray:
        cols = self.columns
        if column not in cols:
            raise KeyError(f"{column!r}: expected a steps.csv column ({', '.join(cols)})")
        return cols[column]

    def to_dataframe(self) -> Any:
        """The steps as a pandas DataFrame, one row per event (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise BeliefsimError(
                "to_dataframe: needs pandas: pip install 'beliefsim[notebook]'"
            ) from None
        return pd.DataFrame(self.columns)

    def save(self, out: str | Path) -> Path:
        """Write the run record to ``out``: the same bytes as ``beliefsim run --out``."""
        from beliefsim.record.writer import write_run

        return write_run(self, out)

    # -- what draws it: the views sit floors above the record, so the API fills VIEWS
    # (api/results.py) and these call them (docs/ARCHITECTURE.md, "One record class")
    def plot(
        self, kind: str = "trajectory", *others: RunRecord, labels: Sequence[str] = ()
    ) -> Figure:
        """A figure of ``beliefsim plot``: one of ``beliefsim.api.RUN_FIGURES``, this record
        (and ``others`` over the same truth) drawn together."""
        fig: Figure = _view("plot")(self, kind, *others, labels=labels)
        return fig

    def animate(
        self, fps: float = 10.0, speed: float | None = None, size: tuple[int, int] = (800, 600)
    ) -> Any:
        """The animation as a GIF a notebook shows inline (needs pygame: the viz extra)."""
        return _view("animate")(self, fps, speed, size)

    def _repr_html_(self) -> str:
        out: str = _view("html")(self)
        return out


#: What draws a record (``plot``, ``animate``, ``html``): the API registers the views'
#: functions here when it is imported (``beliefsim.api.results``), so that a record has
#: one class whichever floor made it.
VIEWS: dict[str, Callable[..., Any]] = {}


def _view(name: str) -> Callable[..., Any]:
    if name not in VIEWS:
        raise BeliefsimError(
            f"RunRecord.{name}: the views are registered by the API: import beliefsim.api "
            "(import beliefsim as bs; bs.run gives records that draw themselves)"
        )
    return VIEWS[name]
