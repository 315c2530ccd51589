"""Models named in scenario files: ``model = "module:Class"`` with ``params``.

The module is imported from the scenario file's folder first, then from the Python
path. A module that is one ``.py`` file in that folder is read as bytes and run from
them (``UserRef.code``), so a run record can carry it beside its scenario.toml and
``beliefsim run DIR`` reruns the same code on another machine. A scenario that names
Python code runs that code: read a scenario from someone else as you would read
their script.

Errors raised inside a user's own code are theirs to fix: ``user_frames`` finds the
frames of a traceback that are not beliefsim's, so the command line shows those and
hides ours.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import re
import sys
import traceback
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from beliefsim.errors import ScenarioError

F = TypeVar("F", bound=Callable[..., Any])

#: ``module:Class``: a dotted module path, a colon, a (possibly dotted) class name
_REF = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
#: the package's own folder: frames there are ours, not the user's
_OURS = str(Path(__file__).resolve().parents[1])

#: modules run from their bytes, by (name, sha-256 of the bytes): one module object per code
_FROM_CODE: dict[tuple[str, str], types.ModuleType] = {}


@dataclass(frozen=True)
class UserRef:
    """What a scenario file says of a model written in Python, and where its code came
    from. Two refs are equal when they name the same class with the same params."""

    module: str
    qualname: str
    params_json: str  # the keyword arguments, canonical JSON (sorted keys)
    #: the file the module was read from (None: not a file, e.g. a built-in module)
    file: str | None = field(default=None, compare=False)
    #: its bytes when it is one .py file in the scenario's folder (a record carries it)
    code: bytes | None = field(default=None, compare=False)
    #: the scenario's folder, searched before the Python path
    root: str | None = field(default=None, compare=False)

    @property
    def name(self) -> str:
        return f"{self.module}:{self.qualname}"

    @property
    def params(self) -> dict[str, Any]:
        out: dict[str, Any] = json.loads(self.params_json)
        return out

    @property
    def carried(self) -> str | None:
        """The file name a run record carries the module under (None: not carried)."""
        return f"{self.module}.py" if self.code is not None else None

    @property
    def where(self) -> str:
        """Where the class is, for messages: ``pendulum_models.py: Pendulum``."""
        return f"{self.file}: {self.qualname}" if self.file else self.name


def parse_ref(value: Any, path: str) -> tuple[str, str]:
    if not isinstance(value, str) or not _REF.match(value):
        raise ScenarioError(path, f"expected module:Class (e.g. my_models:Pendulum), got {value!r}")
    module, _, qualname = value.partition(":")
    return module, qualname


def _params(value: Any, path: str) -> str:
    if not isinstance(value, Mapping):
        raise ScenarioError(path, f"expected a table of keyword arguments, got {value!r}")
    for key in value:
        if not str(key).isidentifier():
            raise ScenarioError(f"{path}.{key}", "expected a keyword argument's name")
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _run_code(module: str, code: bytes, file: str) -> types.ModuleType:
    key = (module, hashlib.sha256(code).hexdigest())
    if key in _FROM_CODE:
        sys.modules[module] = _FROM_CODE[key]
        return _FROM_CODE[key]
    mod = types.ModuleType(module)
    mod.__file__ = file
    previous = sys.modules.get(module)
    sys.modules[module] = mod  # dataclasses and pickle look the module up by name
    try:
        exec(compile(code, file, "exec"), mod.__dict__)
    except BaseException:
        if previous is None:
            sys.modules.pop(module, None)
        else:
            sys.modules[module] = previous
        raise
    _FROM_CODE[key] = mod
    return mod


def _import(
    module: str, root: Path | None, path: str
) -> tuple[types.ModuleType, str | None, bytes | None]:
    """(the module, the file it came from, its bytes when it is a file in root)."""
    if root is not None and "." not in module:
        here = root / f"{module}.py"
        if here.is_file():
            code = here.read_bytes()
            return _run_code(module, code, str(here)), str(here), code
    added = root is not None and str(root) not in sys.path
    if added:
        sys.path.insert(0, str(root))
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name is None or not module.startswith(e.name):
            raise  # the user's module imports something missing: theirs to see
        folder = f"{root}/ or " if root is not None else ""
        raise ScenarioError(
            path, f"expected a module in {folder}the Python path, got no module named {e.name!r}"
        ) from None
    finally:
        if added:
            sys.path.remove(str(root))
    return mod, getattr(mod, "__file__", None), None


def load(value: Any, params: Any, root: Path | None, path: str) -> tuple[UserRef, Any]:
    """The ref a scenario table names and the object it builds (``Class(**params)``).

    ``path`` is the table's dotted field (``motion``, ``sensors[0]``).
    """
    module, qualname = parse_ref(value, f"{path}.model")
    params_json = _params({} if params is None else params, f"{path}.params")
    mod, file, code = _import(module, root, f"{path}.model")
    cls: Any = mod
    for part in qualname.split("."):
        if not hasattr(cls, part):
            where = f" ({file})" if file else ""
            raise ScenarioError(
                f"{path}.model", f"expected a class {qualname} in module {module}{where}, got none"
            )
        cls = getattr(cls, part)
    ref = UserRef(module, qualname, params_json, file, code, None if root is None else str(root))
    try:
        obj = cls(**ref.params)
    except TypeError as e:
        if not _raised_here(e):
            raise
        raise ScenarioError(f"{path}.params", f"{ref.qualname}(...): {e}") from None
    return ref, UserModel(ref, obj)


def _raised_here(err: BaseException) -> bool:
    """The TypeError came from calling the class (bad keyword arguments), not from
    inside its own __init__."""
    tb = err.__traceback__
    depth = 0
    while tb is not None:
        depth += 1
        tb = tb.tb_next
    return depth <= 1


def attribute(obj: Any, ref: UserRef, name: str, path: str, default: Any = None) -> Any:
    value = getattr(obj, name, default)
    if value is None:
        raise ScenarioError(f"{path}.model", f"expected {ref.where} to have {name}, got none")
    return value


def names(obj: Any, ref: UserRef, attr: str, path: str, default: Any = None) -> tuple[str, ...]:
    raw = attribute(obj, ref, attr, path, default)
    out = tuple(raw) if isinstance(raw, list | tuple) else ()
    if len(out) != len(raw) or not all(isinstance(v, str) and v.isidentifier() for v in out):
        raise ScenarioError(
            f"{path}.model", f"expected {ref.where}.{attr} to be a tuple of names, got {raw!r}"
        )
    if len(set(out)) != len(out):
        raise ScenarioError(
            f"{path}.model", f"expected {ref.where}.{attr} to be distinct, got {raw!r}"
        )
    return out


def flags(obj: Any, ref: UserRef, count: int, path: str) -> tuple[bool, ...]:
    raw = getattr(obj, "angular", (False,) * count)
    out = tuple(bool(a) for a in raw) if isinstance(raw, list | tuple) else ()
    if len(out) != count:
        raise ScenarioError(
            f"{path}.model", f"expected {ref.where}.angular to be {count} booleans, got {raw!r}"
        )
    return out


def matrix(obj: Any, ref: UserRef, path: str) -> tuple[tuple[float, ...], ...]:
    raw = attribute(obj, ref, "noise_cov", path)
    try:
        a = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.zeros((0, 1))
    if a.ndim != 2 or a.shape[0] != a.shape[1] or not np.all(np.isfinite(a)):
        raise ScenarioError(
            f"{path}.model",
            f"expected {ref.where}.noise_cov to be a square matrix of numbers, got {raw!r}",
        )
    return tuple(tuple(float(v) for v in row) for row in a)


# -- the user's own frames ------------------------------------------------------------


def user_frames(err: BaseException) -> list[traceback.FrameSummary]:
    """The frames of ``err``'s traceback from the user's first on (the user's code and
    what it called); empty when the error did not pass through user code. User code is
    a file neither beliefsim's nor an installed library's (the interpreter's prefix)."""
    frames = traceback.extract_tb(err.__traceback__)
    for i, fr in enumerate(frames):
        if _users(fr.filename):
            return list(frames[i:])
    return []


def _resolved(filename: str) -> str:
    try:
        return str(Path(filename).resolve())
    except OSError:
        return filename


def _users(filename: str) -> bool:
    if filename.startswith("<"):  # <string>, <frozen ...>; a notebook cell's is a file
        return filename.startswith("<ipython-input")
    where = _resolved(filename)
    libraries = {str(Path(p).resolve()) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    return not where.startswith(_OURS) and not any(where.startswith(p) for p in libraries)


def render(err: BaseException) -> str:
    """The user's part of the traceback of ``err``, as Python prints it, under a line
    that says where it was raised (``badmod.py, line 6, in Raising.h: ZeroDivisionError:
    division by zero``)."""
    frames = user_frames(err)
    tb = err.__traceback__
    while tb is not None and not _users(tb.tb_frame.f_code.co_filename):
        tb = tb.tb_next
    first = frames[0]
    name = tb.tb_frame.f_code.co_qualname if tb is not None else first.name
    what = "".join(traceback.format_exception_only(type(err), err)).strip().splitlines()[-1]
    lines = [f"{first.filename}, line {first.lineno}, in {name}: {what}\n"]
    lines.append("Traceback (your code's frames; beliefsim's are hidden):\n")
    lines += traceback.format_list(frames)
    lines += traceback.format_exception_only(type(err), err)
    return "".join(lines)


def shows_users_frames(fn: F) -> F:
    """``fn``, re-raising an error raised in the user's code with its traceback starting
    at the user's first frame (the API: a notebook shows the user's frames, not the
    library's between them)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Exception as err:
            tb = err.__traceback__
            while tb is not None and not _users(tb.tb_frame.f_code.co_filename):
                tb = tb.tb_next
            if tb is None:
                raise
            raise err.with_traceback(tb) from None

    return wrapper  # type: ignore[return-value]


class UserModel:
    """A user's model object as a scenario holds it: every attribute is the object's,
    and a pickled copy (a worker process of ``mc --workers``) builds the object again
    from its ref (the module's bytes, or its import), not from its class by name."""

    __slots__ = ("obj", "ref")

    def __init__(self, ref: UserRef, obj: Any) -> None:
        self.ref = ref
        self.obj = obj

    def __getattr__(self, name: str) -> Any:
        return getattr(self.obj, name)

    def __reduce__(self) -> tuple[Any, tuple[UserRef]]:
        return (rebuild, (self.ref,))


def rebuild(ref: UserRef) -> UserModel:
    """The object ``ref`` names, built again (in another process)."""
    if ref.code is not None and ref.file is not None:
        mod = _run_code(ref.module, ref.code, ref.file)
    else:
        root = ref.root
        if root is not None and root not in sys.path:
            sys.path.insert(0, root)
        mod = importlib.import_module(ref.module)
    cls: Any = mod
    for part in ref.qualname.split("."):
        cls = getattr(cls, part)
    return UserModel(ref, cls(**ref.params))


def check_jacobians(sc: Any) -> None:
    """ModelError naming the model (its file and class), the method, the entry and the
    size when a Jacobian of a model written in Python is not the derivative of its f or
    h: checked at the initial state and at four states drawn around it (fixed seed)."""
    from beliefsim.models.python import check_motion, check_sensor

    rng = np.random.default_rng(0)
    m0, P0 = sc.initial_mean(), sc.initial_covariance()
    L = np.linalg.cholesky(P0 + 1e-2 * np.eye(len(m0)))
    states = [m0] + [m0 + L @ rng.standard_normal(len(m0)) for _ in range(4)]
    if sc.data is not None:
        u0 = sc.data.controls_u[0]
    else:
        u0 = sc.controls()[0] if sc.steps else np.zeros(len(sc.motion.inputs))
    if sc.motion.type == "python":
        check_motion(sc.truth_motion(), states, u0)
    for spec, model in zip(sc.sensors, sc.filter_sensors(), strict=True):
        if spec.type == "python":
            check_sensor(model, states)
