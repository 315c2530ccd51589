"""The motion, sensor and filter tables of a scenario file, parsed and checked into
their specs (``scenarios.values``); ``scenarios.schema`` parses the rest of the file
and calls these."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from beliefsim.errors import ScenarioError
from beliefsim.filters import registry
from beliefsim.scenarios.checks import (
    choice,
    covariance,
    fail,
    flag,
    number,
    positive,
    positive_int,
    string,
    table,
)
from beliefsim.scenarios.estimated import (
    slam_filter,
)
from beliefsim.scenarios.keys import Key, get
from beliefsim.scenarios.kinds import MOTION_KINDS, SENSOR_KINDS
from beliefsim.scenarios.values import (
    FilterSpec,
    MotionSpec,
    SensorSpec,
)


def parse_motion(raw: Any, root: Path | None = None) -> MotionSpec:
    """``[motion]``, by its kind's own parser (``scenarios/kinds``)."""
    if not isinstance(raw, Mapping):
        raise fail("motion", "a table", raw)
    kind = choice(raw.get("type"), "motion.type", tuple(MOTION_KINDS))
    return MOTION_KINDS[kind].parse(raw, root)


def parse_sensor(
    raw: Any, path: str, motion: MotionSpec, data_run: bool = False, root: Path | None = None
) -> SensorSpec:
    """One ``[[sensors]]`` table, by its kind's own parser (``scenarios/kinds``)."""
    if not isinstance(raw, Mapping):
        raise fail(path, "a table", raw)
    kind = choice(raw.get("type"), f"{path}.type", tuple(SENSOR_KINDS))
    return SENSOR_KINDS[kind].parse(raw, path, motion, data_run, root)


#: ``[filter]``'s keys (each filter's own options beside them: filters/registry.py)
FILTER_KEYS = (
    Key("type", "the filter: kf, ekf, ukf, pf"),
    Key("process_noise_scale", "Q's scale (a mistuned filter: > 1 or < 1)", 1.0),
    Key("measurement_noise_scale", "each R's scale", 1.0),
    Key("process_noise_cov", "the filter's own Sigma_w", None, "the motion's"),
    Key("measurement_noise_cov", "the filter's own R, one per sensor", None, "the sensors'"),
    Key("smooth", "add the smoother's estimate (RTS; full SLAM with GTSAM)", False),
    Key("jacobians", "SLAM: standard or first_estimates (Huang et al. 2008)", "standard"),
)


def parse_filter(raw: Any, motion: MotionSpec, sensors: tuple[SensorSpec, ...]) -> FilterSpec:
    kind_raw = raw.get("type") if isinstance(raw, Mapping) else None
    known = isinstance(kind_raw, str) and kind_raw in registry.names()
    opts = registry.options(kind_raw) if known else {}  # type: ignore[arg-type]
    t = table(raw, "filter", ("type",), tuple(k.name for k in FILTER_KEYS[1:]) + tuple(opts))
    kind = string(t["type"], "filter.type")
    if kind not in registry.names():
        raise fail("filter.type", f"one of {', '.join(registry.names())}", kind)
    params = []
    for key, opt in sorted(opts.items()):
        path = f"filter.{key}"
        v = t.get(key, opt.default)
        if opt.kind == "int":
            params.append((key, float(positive_int(v, path))))
        elif opt.kind == "positive":
            params.append((key, positive(v, path)))
        elif opt.kind == "fraction":
            x = number(v, path)
            if not 0.0 <= x <= 1.0:
                raise fail(path, "a number from 0 to 1", v)
            params.append((key, x))
        else:
            params.append((key, number(v, path)))
    if registry.is_linear_only(kind):
        nonlinear = ", ".join(f for f in registry.names() if not registry.is_linear_only(f))
        if motion.type != "linear":
            raise ScenarioError(
                "filter.type",
                f"expected a filter for nonlinear models ({nonlinear}) with motion "
                f"{motion.type!r}, got {kind!r}",
            )
        for i, s in enumerate(sensors):
            if s.type != "linear":
                raise ScenarioError(
                    "filter.type",
                    f"expected a filter for nonlinear models ({nonlinear}) with "
                    f"sensors[{i}] of type {s.type!r}, got {kind!r}",
                )
    nw = len(motion.noise_cov)  # the motion's noise input w: its own covariance's size
    q_cov = (
        covariance(t["process_noise_cov"], "filter.process_noise_cov", nw)
        if "process_noise_cov" in t
        else motion.noise_cov
    )
    if "measurement_noise_cov" in t:
        r_raw = t["measurement_noise_cov"]
        if not isinstance(r_raw, list) or len(r_raw) != len(sensors):
            raise fail(
                "filter.measurement_noise_cov",
                f"a list of {len(sensors)} matrices (one per sensor)",
                r_raw,
            )
        r_cov = tuple(
            covariance(r, f"filter.measurement_noise_cov[{i}]", len(s.measurement_names))
            for i, (r, s) in enumerate(zip(r_raw, sensors, strict=True))
        )
    else:
        r_cov = tuple(s.noise_cov for s in sensors)
    return FilterSpec(
        type=kind,
        process_noise_cov=q_cov,
        measurement_noise_cov=r_cov,
        process_noise_scale=positive(
            get(t, FILTER_KEYS, "process_noise_scale"), "filter.process_noise_scale"
        ),
        measurement_noise_scale=positive(
            get(t, FILTER_KEYS, "measurement_noise_scale"), "filter.measurement_noise_scale"
        ),
        params=tuple(params),
        smooth=_smooth(get(t, FILTER_KEYS, "smooth"), kind),
        jacobians=slam_filter(t, kind, motion, sensors),
    )


def _smooth(value: Any, kind: str) -> bool:
    on = flag(value, "filter.smooth")
    if on and kind not in ("kf", "ekf", "ukf"):
        raise ScenarioError(
            "filter.smooth", f"expected a filter with a smoother (kf, ekf, ukf), got {kind!r}"
        )
    return on
