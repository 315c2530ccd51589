"""How an unknown association did (SPEC, "Build the map"; decision 0022): summary.json's
``association``, from steps.csv's ``landmark`` (the filter's id, empty: none) and
``true_landmark`` (the truth's or the data's label, empty: clutter)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from beliefsim.record.model import DEFERRED, NEW_LANDMARK, REJECTED, UPDATE, RunRecord

#: a measurement's rows, whatever became of it
MEASURED = np.array([UPDATE, REJECTED, NEW_LANDMARK, DEFERRED], dtype=np.int8)


def association_rows(record: RunRecord) -> dict[str, NDArray[np.bool_]]:
    """Per row (E,) of the sensor with an unknown association, what became of its
    measurement: ``correct``, ``wrong``, ``missed``, ``clutter`` (a false report),
    ``new_from_clutter`` (a false report that placed a landmark), ``measured`` (any
    measurement of that sensor). A measurement of a true landmark t is correct when it
    went to t's home, wrong when to another, missed when to none; t's home is t itself
    with a known map, and in SLAM the filter's landmark most of t's measurements went
    to. Clutter that went to a landmark is wrong too, except where it placed one."""
    sc = record.scenario
    j = next(i for i, s in enumerate(sc.sensors) if s.association != "known")
    assert record.true_landmark is not None
    measured = (record.sensor == j) & np.isin(record.event, MEASURED)
    ids = np.where(measured, record.landmark, -1)
    labels = np.where(measured, record.true_landmark, -1)
    real = measured & (labels >= 0)
    if record.slam is None:  # a known map: the filter's ids are the map's
        to_home = ids == labels
    else:
        home = np.full(int(labels.max(initial=-1)) + 1, -2, dtype=np.int64)
        for t in np.unique(labels[real & (ids >= 0)]).tolist():
            home[t] = int(np.argmax(np.bincount(ids[(labels == t) & (ids >= 0)])))
        to_home = real & (ids == home[np.maximum(labels, 0)])
    clutter = measured & (labels < 0)
    new = clutter & (record.event == NEW_LANDMARK)
    return {
        "measured": measured,
        "correct": real & to_home,
        "wrong": (real & (ids >= 0) & ~to_home) | (clutter & (ids >= 0) & ~new),
        "missed": real & (ids < 0),
        "clutter": clutter,
        "new_from_clutter": new,
    }


def association_counts(record: RunRecord) -> dict[str, int]:
    """summary.json's ``association``: how many of each of ``association_rows``, the
    clutter rejected, and ``duplicates``: the filter's landmarks whose measurements
    mostly have a label that another of its landmarks already has most."""
    rows = association_rows(record)
    assert record.true_landmark is not None
    measured = rows["measured"]
    ids, labels = record.landmark[measured], record.true_landmark[measured]
    j = int(record.sensor[measured][0]) if measured.any() else 0
    L = (len(record.scenario.sensors[j].landmarks) if record.slam is None
         else len(record.slam.created))  # fmt: skip
    mostly = np.full(L, -1, dtype=np.int64)
    for lm in range(L):
        got = labels[ids == lm]
        if len(got):
            values, counts = np.unique(got, return_counts=True)
            mostly[lm] = int(values[np.argmax(counts)])
    held = mostly[mostly >= 0]
    return {
        "measurements": int(measured.sum()),
        "correct": int(rows["correct"].sum()),
        "wrong": int(rows["wrong"].sum()),
        "new_from_clutter": int(rows["new_from_clutter"].sum()),
        "duplicates": int(len(held) - len(np.unique(held))),
        "missed": int(rows["missed"].sum()),
        "clutter": int(rows["clutter"].sum()),
        "clutter_rejected": int(np.sum(rows["clutter"] & (record.landmark < 0))),
    }
