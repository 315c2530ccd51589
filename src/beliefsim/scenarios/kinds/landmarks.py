"""The landmark sensors: ``range_bearing`` (the seed's q2b), ``range`` (ranging beacons:
a bias and a scale, known or estimated) and ``bearing``; each measures every landmark of
a map in view, and SLAM may estimate the map (``estimate_landmarks``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import (
    Vector,
    covariance,
    fail,
    flag,
    gate,
    number,
    positive,
    positive_int,
    vector,
)
from beliefsim.scenarios.estimated import SCALE_KEYS, estimate_landmarks_key, scale_keys
from beliefsim.scenarios.keys import Key, check, get
from beliefsim.scenarios.kinds import EVERY, GATE, TYPE, SensorKind, gate_entry, register
from beliefsim.scenarios.sensing import SENSING, sensing_keys, sensing_table

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec

#: every landmark sensor's keys (and the association and imperfection keys of sensing.py)
COMMON = (
    TYPE, EVERY,
    Key("landmark", "the seed's one landmark [x, y]", None, "landmark or landmarks"),
    Key("landmarks", "the map [[x, y], ...]", None, "landmark or landmarks"),
    Key("max_range", "landmarks farther than this (m) from the truth are not seen", None,
        "all seen"),
    GATE,
    Key("estimate_landmarks", "SLAM: the filter is not given the map and builds it", False),
)  # fmt: skip
#: the range sensor's own keys: its bias and scale, known or estimated
RANGE = (
    Key("bias", "a known range bias (m), added to every reading", 0.0),
    Key("estimate_bias", "estimate the bias online (a state bias_j)", False),
    Key("bias_prior", "its prior [mean, variance] (m, m²)", (0.0, 1.0),
        "= [0.0, 1.0] when estimated"),
    Key("bias_walk", "its random walk (variance per second)", 0.0),
    *SCALE_KEYS,
)  # fmt: skip


def keys_of(kind: str) -> tuple[Key, ...]:
    from beliefsim.scenarios.values import LANDMARK_PARTS

    parts = ", ".join(LANDMARK_PARTS[kind])
    noise = Key("noise_cov", f"R of each landmark's measurement ({parts})")
    return COMMON[:2] + (noise,) + COMMON[2:] + (RANGE if kind == "range" else ()) + SENSING


def _parse(kind: str) -> Any:
    def parse(
        raw: Mapping[str, Any], path: str, motion: MotionSpec, data_run: bool, root: Path | None
    ) -> SensorSpec:
        from beliefsim.scenarios.values import LANDMARK_PARTS, SensorSpec

        t = check(raw, path, keys_of(kind))
        keys = COMMON + RANGE  # the defaults of keys this kind lacks hold for it too
        if not motion.heading:
            raise ScenarioError(
                f"{path}.type",
                f"expected a motion model with a heading (diff_drive, odometry, se2) for {kind}",
            )
        slam = estimate_landmarks_key(t, path, kind)
        landmarks = _landmarks(t, path, data_run and slam)
        prior: Vector | None = None
        if flag(get(t, keys, "estimate_bias"), f"{path}.estimate_bias"):
            prior = vector(list(get(t, keys, "bias_prior")), f"{path}.bias_prior", 2)
            if prior[1] <= 0:
                raise fail(f"{path}.bias_prior", "[mean, variance] with a variance > 0", prior)
        elif "bias_prior" in t or "bias_walk" in t:
            key = "bias_prior" if "bias_prior" in t else "bias_walk"
            raise ScenarioError(f"{path}.{key}", "expected estimate_bias = true beside it")
        walk = number(get(t, keys, "bias_walk"), f"{path}.bias_walk")
        if walk < 0:
            raise fail(f"{path}.bias_walk", "a variance per second >= 0", t["bias_walk"])
        return SensorSpec(
            type=kind,
            every=positive_int(t["every"], f"{path}.every"),
            noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", len(LANDMARK_PARTS[kind])),
            landmarks=landmarks,
            listed="landmarks" in t,
            max_range=positive(t["max_range"], f"{path}.max_range") if "max_range" in t else None,
            names=LANDMARK_PARTS[kind],
            bias=number(get(t, keys, "bias"), f"{path}.bias"),
            bias_prior=prior,
            bias_walk=walk,
            **scale_keys(t, path),
            gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
            estimate_landmarks=slam,
            **sensing_keys(t, path, kind, data_run, slam),
        )

    return parse


def _landmarks(t: Mapping[str, Any], path: str, mapless: bool) -> tuple[Vector, ...]:
    """``landmarks = [[x, y], ...]`` or the seed's ``landmark = [x, y]``; SLAM on recorded
    data may give neither (the data's labels name the landmarks)."""
    if mapless and not ({"landmark", "landmarks"} & set(t)):
        return ()
    if ("landmark" in t) == ("landmarks" in t):
        raise ScenarioError(
            path,
            "expected one of landmark = [x, y] or landmarks = [[x, y], ...], got "
            + ("both" if "landmark" in t else "neither"),
        )
    if "landmark" in t:
        return (vector(t["landmark"], f"{path}.landmark", 2),)
    raw_l = t["landmarks"]
    if not isinstance(raw_l, list) or not raw_l:
        raise fail(f"{path}.landmarks", "a non-empty list of [x, y] pairs", raw_l)
    return tuple(vector(p, f"{path}.landmarks[{i}]", 2) for i, p in enumerate(raw_l))


def table_of(s: SensorSpec) -> dict[str, Any]:
    d: dict[str, Any] = {}
    if s.listed:
        d["landmarks"] = [list(p) for p in s.landmarks]
    elif s.landmarks:  # a SLAM data run may have no map: its labels name the landmarks
        d["landmark"] = s.landmark
    if s.max_range is not None:
        d["max_range"] = s.max_range
    if s.bias:
        d["bias"] = s.bias
    if s.bias_prior is not None:
        d |= {"estimate_bias": True, "bias_prior": s.bias_prior, "bias_walk": s.bias_walk}
    if s.scale_prior is not None:
        d |= {"estimate_scale": True, "scale_prior": s.scale_prior, "scale_walk": s.scale_walk}
    d |= gate_entry(s)
    if s.estimate_landmarks:
        d["estimate_landmarks"] = True
    return d | sensing_table(s)


def _models(kind: str) -> Any:
    def models(
        spec: SensorSpec, noise_cov: Any, bias_state: int | None, scale_state: int | None
    ) -> tuple[MeasurementModel, ...]:
        from beliefsim.models import BearingOnly, RangeBearing, RangeOnly

        if kind == "range":
            return tuple(
                RangeOnly(np.array(p), noise_cov, bias=spec.bias, bias_state=bias_state,
                          scale_state=scale_state)
                for p in spec.landmarks
            )  # fmt: skip
        cls = RangeBearing if kind == "range_bearing" else BearingOnly
        return tuple(cls(np.array(p), noise_cov) for p in spec.landmarks)

    return models


def describe(s: SensorSpec) -> str:
    what = s.type.replace("_", "/")
    if s.estimate_landmarks:
        return f"{what}, the map estimated (the truth's: {len(s.landmarks)} landmarks)"
    near = "" if s.max_range is None else f" within {s.max_range:g} m"
    return f"{what} to {[list(p) for p in s.landmarks]}{near}"


def _slam_range_bearing(
    spec: SensorSpec, R: Any, bias_state: int | None, scale_state: int | None
) -> MeasurementModel:
    from beliefsim.models import RangeBearing

    return RangeBearing(np.zeros(2), R)  # placed at its first sighting (filters/slam.py)


def _slam_range(
    spec: SensorSpec, R: Any, bias_state: int | None, scale_state: int | None
) -> MeasurementModel:
    from beliefsim.models import RangeOnly

    # placed once its sightings make it unambiguous (sim/mapping.py, decision 0020)
    return RangeOnly(np.zeros(2), R, bias=spec.bias, bias_state=bias_state,
                     scale_state=scale_state)  # fmt: skip


# what each kind's z says of the range and bearing (from the heading) to its landmark:
# what it does not measure is the estimate's own (its range, its bearing to the landmark)
POLAR = {
    "range_bearing": lambda z, seen, toward: (float(z[0]), float(z[1])),
    "range": lambda z, seen, toward: (float(z[0]), toward),
    "bearing": lambda z, seen, toward: (seen, float(z[0])),
}


def _slam_bearing(
    spec: SensorSpec, R: Any, bias_state: int | None, scale_state: int | None
) -> MeasurementModel:
    from beliefsim.models import BearingOnly

    # placed where a later ray crosses its first one (sim/mapping.py, decision 0028)
    return BearingOnly(np.zeros(2), R)


SLAM = {"range_bearing": _slam_range_bearing, "range": _slam_range, "bearing": _slam_bearing}
LANES = {"range_bearing": ("dd",)}  # the differential drive's kernel holds range/bearing
# range-only and bearing-only SLAM run run by run in the numpy engine's place (SlamStack
# holds range_bearing)
BATCHED = {
    "range_bearing": lambda s: True,
    "range": lambda s: not s.estimate_landmarks,
    "bearing": lambda s: not s.estimate_landmarks,
}

for _name in ("range_bearing", "range", "bearing"):
    register(SensorKind(name=_name, parse=_parse(_name), table=table_of, models=_models(_name),
                        describe=describe, landmark=True, keys=keys_of(_name),
                        polar=POLAR[_name], slam_model=SLAM.get(_name),
                        batched=BATCHED[_name], lanes=LANES.get(_name, ())))  # fmt: skip
