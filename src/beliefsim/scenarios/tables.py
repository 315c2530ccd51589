"""The motion, sensor and filter tables of a scenario file, parsed and checked into
their specs (``scenarios.values``); ``scenarios.schema`` parses the rest of the file
and calls these."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from beliefsim.errors import ScenarioError
from beliefsim.filters import registry
from beliefsim.scenarios import pytables
from beliefsim.scenarios.checks import (
    Matrix,
    Vector,
    choice,
    covariance,
    fail,
    flag,
    matrix,
    number,
    positive,
    positive_int,
    string,
    table,
    vector,
)
from beliefsim.scenarios.estimated import (
    estimate_landmarks_key,
    scale_keys,
    slam_filter,
    turn_bias_keys,
)
from beliefsim.scenarios.sensing import KEYS, sensing_keys
from beliefsim.scenarios.values import (
    LANDMARK_PARTS,
    MOTION_TYPES,
    SENSOR_TYPES,
    FilterSpec,
    MotionSpec,
    SensorSpec,
)

SENSING_KEYS = tuple(KEYS)


def parse_motion(raw: Any, root: Path | None = None) -> MotionSpec:
    if not isinstance(raw, Mapping):
        raise fail("motion", "a table", raw)
    kind = choice(raw.get("type"), "motion.type", MOTION_TYPES)
    if kind == "python":  # scenarios/pytables.py: named (module:Class) or described
        if pytables.named(raw):
            return pytables.named_motion(raw, root)
        return pytables.described_motion(raw, _names)
    if kind == "odometry":
        t = table(
            raw, "motion", ("type",),
            ("noise_cov", "distance_noise", "turn_noise", "turn_per_metre", "floor",
             "estimate_turn_bias", "turn_bias_prior", "turn_bias_walk", "turn_bias_still"),
        )  # fmt: skip
        eye = ((1.0, 0.0), (0.0, 1.0))
        vals = {}
        for key in ("distance_noise", "turn_noise", "turn_per_metre"):
            vals[key] = number(t.get(key, 0.0), f"motion.{key}")
            if vals[key] < 0:
                raise fail(f"motion.{key}", "a standard deviation >= 0", t[key])
        floor = vector(t.get("floor", [0.0, 0.0]), "motion.floor", 2)
        if min(floor) < 0:
            raise fail("motion.floor", "two standard deviations >= 0 (m, rad)", t["floor"])
        return MotionSpec(
            type=kind,
            noise_cov=covariance(t.get("noise_cov", eye), "motion.noise_cov", 2),
            floor=floor,
            distance_noise=vals["distance_noise"],
            turn_noise=vals["turn_noise"],
            turn_per_metre=vals["turn_per_metre"],
            **turn_bias_keys(t),
        )
    if kind == "se2":  # SE(2) increments (models/increments.py): their covariance, 3x3
        t = table(raw, "motion", ("type", "noise_cov"))
        return MotionSpec(type=kind, noise_cov=covariance(t["noise_cov"], "motion.noise_cov", 3))
    if kind == "linear":
        t = table(raw, "motion", ("type", "A"), ("B", "inputs", "names", "noise_cov",
                                                 "process_cov"))  # fmt: skip
        A = matrix(t["A"], "motion.A", (None, None))
        n = len(A)
        if len(A[0]) != n:
            raise ScenarioError("motion.A", f"expected a square matrix, got {n}x{len(A[0])}")
        B: Matrix = ()
        inputs: tuple[str, ...] | None = ()
        if "B" in t:
            B = matrix(t["B"], "motion.B", (n, None))
            p = len(B[0])
            inputs = _names(t, "motion.inputs", p, ("u_r", "u_l") if p == 2 else
                            tuple(f"u{i}" for i in range(p)))  # fmt: skip
        elif "inputs" in t:
            raise ScenarioError("motion.inputs", "expected B (n x p) beside it")
        names = _names(t, "motion.names", n, ()) if "names" in t else ()
        if ("noise_cov" in t) == ("process_cov" in t):
            raise ScenarioError(
                "motion",
                "expected one of noise_cov (Sigma_w on the velocity) or process_cov (the "
                "per-step covariance), got " + ("both" if "noise_cov" in t else "neither"),
            )
        key = "noise_cov" if "noise_cov" in t else "process_cov"
        cov = covariance(t[key], f"motion.{key}", n)
        return MotionSpec(
            type=kind, noise_cov=cov, A=A, B=B, names=names, input_names=inputs,
            per_step=key == "process_cov",
        )  # fmt: skip
    t = table(raw, "motion", ("type", "wheel_radius", "wheelbase", "noise_cov"))
    return MotionSpec(
        type=kind,
        noise_cov=covariance(t["noise_cov"], "motion.noise_cov", 2),
        wheel_radius=positive(t["wheel_radius"], "motion.wheel_radius"),
        wheelbase=positive(t["wheelbase"], "motion.wheelbase"),
    )


def _names(
    t: Mapping[str, Any], path: str, count: int, default: tuple[str, ...]
) -> tuple[str, ...]:
    """A list of ``count`` distinct identifiers at ``path`` (or the default)."""
    key = path.rsplit(".", 1)[-1]
    raw = t.get(key, list(default))
    if not isinstance(raw, list) or len(raw) != count:
        raise fail(path, f"a list of {count} names", raw)
    out = tuple(string(v, f"{path}[{i}]") for i, v in enumerate(raw))
    for i, v in enumerate(out):
        if not v.isidentifier():
            raise fail(f"{path}[{i}]", "a name of letters, digits and _", v)
        if v in out[:i]:
            raise fail(f"{path}[{i}]", "distinct names", v)
    return out


def parse_sensor(
    raw: Any, path: str, motion: MotionSpec, data_run: bool = False, root: Path | None = None
) -> SensorSpec:
    if not isinstance(raw, Mapping):
        raise fail(path, "a table", raw)
    kind = choice(raw.get("type"), f"{path}.type", SENSOR_TYPES)
    n = motion.n
    if kind == "python":
        if pytables.named(raw):
            return pytables.named_sensor(raw, path, root, _gate)
        return pytables.described_sensor(raw, path, _names, _gate)
    if kind == "linear":
        t = table(raw, path, ("type", "every", "C", "noise_cov"), ("names", "gate"))
        C = matrix(t["C"], f"{path}.C", (None, n))
        m = len(C)
        default = motion.state_names[:m] if m <= n else tuple(f"z{i}" for i in range(m))
        names_raw = t.get("names", list(default))
        if not isinstance(names_raw, list) or len(names_raw) != m:
            raise fail(f"{path}.names", f"a list of {m} names", names_raw)
        names = tuple(string(v, f"{path}.names[{i}]") for i, v in enumerate(names_raw))
        for i, v in enumerate(names):
            if not v.isidentifier():
                raise fail(f"{path}.names[{i}]", "a name of letters, digits and _", v)
            if v in names[:i]:
                raise fail(f"{path}.names[{i}]", "names distinct within the sensor", v)
        return SensorSpec(
            type=kind,
            every=positive_int(t["every"], f"{path}.every"),
            noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
            C=C,
            names=names,
            gate=_gate(t["gate"], f"{path}.gate") if "gate" in t else None,
        )
    extra = (
        ("bias", "estimate_bias", "bias_prior", "bias_walk", "estimate_scale", "scale_prior",
         "scale_walk")
        if kind == "range"
        else ()
    )  # fmt: skip
    t = table(
        raw, path, ("type", "every", "noise_cov"),
        ("landmark", "landmarks", "max_range", "gate", "estimate_landmarks", *extra,
         *SENSING_KEYS),
    )  # fmt: skip
    if not motion.heading:
        raise ScenarioError(
            f"{path}.type",
            f"expected a motion model with a heading (diff_drive, odometry, se2) for {kind}",
        )
    mapless = (
        data_run
        and estimate_landmarks_key(t, path, kind)
        and not ({"landmark", "landmarks"} & set(t))
    )
    if mapless:  # SLAM on recorded data: the data's labels name the landmarks
        landmarks: tuple[Vector, ...] = ()
    elif ("landmark" in t) == ("landmarks" in t):
        raise ScenarioError(
            path,
            "expected one of landmark = [x, y] or landmarks = [[x, y], ...], got "
            + ("both" if "landmark" in t else "neither"),
        )
    elif "landmark" in t:
        landmarks = (vector(t["landmark"], f"{path}.landmark", 2),)
    else:
        raw_l = t["landmarks"]
        if not isinstance(raw_l, list) or not raw_l:
            raise fail(f"{path}.landmarks", "a non-empty list of [x, y] pairs", raw_l)
        landmarks = tuple(vector(p, f"{path}.landmarks[{i}]", 2) for i, p in enumerate(raw_l))
    m = len(LANDMARK_PARTS[kind])
    prior: Vector | None = None
    if flag(t.get("estimate_bias", False), f"{path}.estimate_bias"):
        prior = vector(t.get("bias_prior", [0.0, 1.0]), f"{path}.bias_prior", 2)
        if prior[1] <= 0:
            raise fail(f"{path}.bias_prior", "[mean, variance] with a variance > 0", prior)
    elif "bias_prior" in t or "bias_walk" in t:
        key = "bias_prior" if "bias_prior" in t else "bias_walk"
        raise ScenarioError(f"{path}.{key}", "expected estimate_bias = true beside it")
    walk = number(t.get("bias_walk", 0.0), f"{path}.bias_walk")
    if walk < 0:
        raise fail(f"{path}.bias_walk", "a variance per second >= 0", t["bias_walk"])
    return SensorSpec(
        type=kind,
        every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
        landmarks=landmarks,
        listed="landmarks" in t,
        max_range=positive(t["max_range"], f"{path}.max_range") if "max_range" in t else None,
        names=LANDMARK_PARTS[kind],
        bias=number(t.get("bias", 0.0), f"{path}.bias"),
        bias_prior=prior,
        bias_walk=walk,
        **scale_keys(t, path),
        gate=_gate(t["gate"], f"{path}.gate") if "gate" in t else None,
        estimate_landmarks=estimate_landmarks_key(t, path, kind),
        **sensing_keys(t, path, kind, data_run, estimate_landmarks_key(t, path, kind)),
    )


def _gate(value: Any, path: str) -> float:
    """A gate: the probability (0 < p < 1) whose chi-square quantile bounds the NIS."""
    p = number(value, path)
    if not 0.0 < p < 1.0:
        raise fail(path, "a probability between 0 and 1 (such as 0.999)", value)
    return p


def parse_filter(raw: Any, motion: MotionSpec, sensors: tuple[SensorSpec, ...]) -> FilterSpec:
    kind_raw = raw.get("type") if isinstance(raw, Mapping) else None
    known = isinstance(kind_raw, str) and kind_raw in registry.names()
    opts = registry.options(kind_raw) if known else {}  # type: ignore[arg-type]
    t = table(
        raw,
        "filter",
        ("type",),
        (
            "process_noise_scale",
            "measurement_noise_scale",
            "process_noise_cov",
            "measurement_noise_cov",
            "smooth",
            "jacobians",
            *opts,
        ),
    )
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
            t.get("process_noise_scale", 1.0), "filter.process_noise_scale"
        ),
        measurement_noise_scale=positive(
            t.get("measurement_noise_scale", 1.0), "filter.measurement_noise_scale"
        ),
        params=tuple(params),
        smooth=_smooth(t.get("smooth", False), kind),
        jacobians=slam_filter(t, kind, motion, sensors),
    )


def _smooth(value: Any, kind: str) -> bool:
    on = flag(value, "filter.smooth")
    if on and kind not in ("kf", "ekf", "ukf"):
        raise ScenarioError(
            "filter.smooth", f"expected a filter with a smoother (kf, ekf, ukf), got {kind!r}"
        )
    return on
