"""``beliefsim.build_scenario``: a scenario over models written in Python, simulated or
on recorded data (files, or arrays held in memory)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from beliefsim.api.names import FilterType
from beliefsim.errors import ModelError
from beliefsim.scenarios.values import Scenario

#: the data files build_scenario takes, by key (as ``[data]`` names them)
DATA_KEYS = ("controls", "measurements", "truth")


def _label(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def build_scenario(
    motion: Any,
    sensors: Sequence[Any],
    *,
    initial_state: Sequence[float],
    initial_cov: Sequence[Sequence[float]],
    steps: int | None = None,
    dt: float | None = None,
    control: Sequence[float] = (),
    segments: Sequence[Mapping[str, float]] = (),
    data: Mapping[str, Any] | None = None,
    initial_t: float = 0.0,
    filter_type: FilterType = "ekf",
    smooth: bool = False,
    seed: int = 0,
    name: str = "custom",
    description: str = "",
) -> Scenario:
    """A scenario over your own models, written in Python (``beliefsim.models.python``
    says what a model class provides).

    Simulated: ``sensors`` are (model, every) pairs, with ``steps`` and ``dt``. On
    recorded data: ``data`` maps ``controls``, ``measurements`` and (optionally)
    ``truth`` each to a CSV file's path or to its columns (a mapping of column name to
    values, e.g. a pandas DataFrame), as a scenario file's ``[data]`` does; ``sensors``
    are then the models alone (the measurements say when each reports) and ``dt`` is
    optional (the steps are the controls' rows, each of its own length).

    The truth and the filter use the models as given (the filter's noise scales and
    covariances can be changed as for any scenario). Each model's Jacobians are checked
    against finite differences of its f or h at the initial state and at four states
    drawn around it: a mismatch is a ``beliefsim.errors.ModelError`` naming the model,
    the method, the entry and the size.
    """
    from beliefsim.scenarios import from_dict, usercode

    models, everys = _sensors(sensors, data is not None)
    inputs = tuple(getattr(motion, "input_names", ()))
    names = tuple(motion.state_names)

    def angular(obj: Any, n: int) -> list[bool]:
        return [bool(a) for a in getattr(obj, "angular", (False,) * n)]

    doc: dict[str, Any] = {
        "name": name, "description": description, "seed": seed,
        "motion": {"type": "python", "model": _label(motion), "names": list(names),
                   "inputs": list(inputs), "angular": angular(motion, len(names)),
                   "noise_cov": np.asarray(motion.noise_cov, dtype=float).tolist()},
        "initial": {"state": [float(v) for v in initial_state],
                    "cov": np.asarray(initial_cov, dtype=float).tolist()}
                   | ({"t": float(initial_t)} if initial_t else {}),
        "sensors": [{"type": "python", "model": _label(m), "names": list(m.names),
                     "angular": angular(m, len(m.names)),
                     "noise_cov": np.asarray(m.noise_cov, dtype=float).tolist()}
                    | ({} if every is None else {"every": every})
                    for m, every in zip(models, everys, strict=True)],
        "filter": {"type": filter_type, "smooth": smooth},
    }  # fmt: skip
    if steps is not None:
        doc["steps"] = steps
    if dt is not None:
        doc["dt"] = dt
    if data is not None:
        doc["data"] = data_table(data)
    if inputs and data is None:
        doc["control"] = dict(zip(inputs, [float(c) for c in control], strict=True))
        if segments:
            doc["control"]["segments"] = [dict(g) for g in segments]
    # the models are given as objects: every check but theirs runs on the document first
    sc = _with_objects(from_dict(doc, "python", Path(".")), motion, models)
    usercode.check_jacobians(sc)
    return sc


def _with_objects(sc: Scenario, motion: Any, models: Sequence[Any]) -> Scenario:
    from dataclasses import replace

    return replace(
        sc,
        motion=replace(sc.motion, model=motion),
        sensors=tuple(replace(spec, model=m) for spec, m in zip(sc.sensors, models, strict=True)),
    )


def _sensors(sensors: Sequence[Any], data_run: bool) -> tuple[list[Any], list[int | None]]:
    """The models and their rates: (model, every) pairs for a simulation, models alone
    on recorded data."""
    models: list[Any] = []
    everys: list[int | None] = []
    for i, item in enumerate(sensors):
        pair = isinstance(item, tuple)
        if pair and data_run:
            raise ModelError(
                f"sensors[{i}]: expected a model alone on recorded data (its measurements "
                "say when it reports), got a (model, every) pair"
            )
        if not pair and not data_run:
            raise ModelError(f"sensors[{i}]: expected a (model, every) pair, got {item!r}")
        models.append(item[0] if pair else item)
        everys.append(item[1] if pair else None)
    return models, everys


def data_table(data: Mapping[str, Any]) -> dict[str, Any]:
    """``[data]`` from paths (str or Path) or columns (read as the CSV they stand for)."""
    from beliefsim.scenarios.data import Inline

    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in DATA_KEYS:
            raise ModelError(f"data: expected keys among {', '.join(DATA_KEYS)}, got {key!r}")
        if isinstance(value, str | os.PathLike):
            out[key] = os.fspath(value)
        elif hasattr(value, "keys"):
            out[key] = Inline(f"{key} (given as columns)", _csv(key, value))
        else:
            raise ModelError(
                f"data.{key}: expected a file's path or a mapping of column name to values, "
                f"got {type(value).__name__}"
            )
    return out


def _csv(key: str, columns: Any) -> bytes:
    keys = list(columns.keys())  # a dict's or a DataFrame's columns
    names = [str(c) for c in keys]
    cols = [np.asarray(columns[c], dtype=np.float64).reshape(-1) for c in keys]
    lengths = {len(c) for c in cols}
    if len(lengths) > 1:
        raise ModelError(
            f"data.{key}: expected columns of one length, got lengths {sorted(lengths)}"
        )
    indices = {"sensor", "landmark"} if key == "measurements" else set()

    def cell(name: str, v: float) -> str:
        if math.isnan(v) or (name == "landmark" and v < 0):
            return ""
        if name in indices and float(v).is_integer():
            return str(int(v))
        return repr(float(v))

    rows = [",".join(cell(n, float(c[r])) for n, c in zip(names, cols, strict=True))
            for r in range(lengths.pop() if lengths else 0)]  # fmt: skip
    return ("\n".join([",".join(names), *rows]) + "\n").encode("utf-8")
