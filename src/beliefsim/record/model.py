"""RunRecord: the arrays of one run, one entry per event (init, predict, update).

E events; n states; M measurement components over all sensors. Cells that do
not apply (controls on update rows, z/nu/nis on predict rows, NEES where P is
singular) hold NaN in memory and are empty in steps.csv.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.scenarios.values import Scenario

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
    """One run: the scenario and its event arrays.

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
