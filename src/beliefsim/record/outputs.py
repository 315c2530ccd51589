"""Where beliefsim may write: never over a file it did not write (docs/decisions/0011).

Two kinds of output, one rule: a command deletes or overwrites only files that
beliefsim wrote as part of the same kind of output.

- **Output directories** (a run record, a Monte Carlo record, a comparison's
  root) are recognised by their *index file* (summary.json, compare.json),
  read and checked for what beliefsim writes there. A new directory is built
  beside its final name and renamed into place (nothing half-written under the
  final name); an empty directory or one that holds an output of the same kind
  gets the new files one by one (a temporary name, then a rename), the old
  output's own files that the new one lacks are removed, and everything else
  in it (figures and reports that ``plot`` and ``report`` put there, the
  user's own files) is left as it was. Anything else is refused with a
  one-line error naming what is in the way.
- **Single files** (figures, GIF/MP4, reports, comparison tables) carry a mark,
  ``written by beliefsim`` in their metadata or text (PNG/SVG/PDF metadata, a
  GIF comment, MP4 metadata, an HTML meta tag, a Markdown footer, a JSON key).
  An existing file is overwritten only when it carries the mark; the check runs
  for every file of a command before any of them is written.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from beliefsim._version import __version__
from beliefsim.errors import RecordError
from beliefsim.scenarios.data import FILES as DATA_FILES

#: The words every single file beliefsim writes carries (MARK_TEXT, with the version).
MARK = "written by beliefsim"
MARK_TEXT = f"{MARK} {__version__}"

# Where a mark sits: near the start (PNG text chunks, SVG metadata, a GIF comment,
# an HTML head) or near the end (PDF info, MP4 metadata, a Markdown footer).
_HEAD = 1 << 20
_TAIL = 8 << 20


def carries_mark(path: Path) -> bool:
    """Whether the existing file ``path`` was written by beliefsim (holds MARK)."""
    mark = MARK.encode("ascii")
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size <= _HEAD + _TAIL:
                return mark in fh.read()
            head = fh.read(_HEAD)
            fh.seek(size - _TAIL)
            return mark in head or mark in fh.read()
    except OSError:
        return False


def _fresh_name(parent: Path, name: str, suffix: str, mkdir: bool) -> Path:
    """A new ``parent/.name.<pid>-<clock>-<n>suffix`` (directory or empty file).

    What tempfile does, without importing tempfile at every start: the process id
    and a clock make the name; a clash only means trying the next one.
    """
    stamp = time.monotonic_ns()
    for attempt in range(1000):
        path = parent / f".{name}.{os.getpid()}-{stamp}-{attempt}{suffix}"
        try:
            if mkdir:
                os.mkdir(path)
            else:
                os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"no fresh name beside {parent / name}")


def _write_bytes(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _what_is_in_the_way(entries: Iterable[str], limit: int = 3) -> str:
    names = sorted(entries)
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def _entries(path: Path) -> list[str]:
    return [p.name + ("/" if p.is_dir() else "") for p in path.iterdir()]


def _nearest_existing(path: Path) -> Path:
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def _check_parent(path: Path, flag: str) -> None:
    parent = _nearest_existing(path)
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise RecordError(
            f"{flag} {path}: cannot write there: {parent} is not a writable directory"
        )


# -- single files ---------------------------------------------------------------------


def check_file(path: Path | str, flag: str = "--out") -> None:
    """Fail (RecordError, one line) when writing ``path`` could lose a user's file.

    A new file, or an existing one that carries beliefsim's mark, may be written.
    """
    path = Path(path)
    if path.is_dir():
        raise RecordError(f"{flag} {path}: expected a file name, got a directory")
    if path.exists() and not carries_mark(path):
        raise RecordError(
            f"{flag} {path}: expected a new file or one written by beliefsim, got a file "
            "beliefsim did not write (move it or choose another name)"
        )
    _check_parent(path, flag)


def write_file(path: Path | str, data: bytes, flag: str = "--out") -> Path:
    """Write ``data`` to ``path`` atomically (a temporary name, then a rename)."""
    return write_into({Path(path).name: data}, Path(path).parent, flag)[0]


def write_into(files: Mapping[str, bytes], out_dir: Path | str, flag: str = "--out") -> list[Path]:
    """Write each of ``files`` (name -> bytes) into ``out_dir`` atomically, each one.

    Every target is checked (check_file) before anything is written, so a refusal
    leaves nothing behind. Other files in ``out_dir`` are left as they are.
    """
    out = Path(out_dir) if str(out_dir) else Path(".")
    if out.exists() and not out.is_dir():
        raise RecordError(f"{flag} {out}: expected a directory, got a file")
    for name in files:
        check_file(out / name, flag)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RecordError(f"{flag} {out}: cannot write there: {e.strerror or e}") from None
    written = []
    for name, data in files.items():
        tmp: Path | None = None
        try:
            tmp = _fresh_name(out, name, ".tmp", mkdir=False)
            _write_bytes(tmp, data)
            os.replace(tmp, out / name)
        except OSError as e:
            if tmp is not None:
                tmp.unlink(missing_ok=True)
            raise RecordError(f"{flag} {out}: cannot write {name}: {e.strerror or e}") from None
        written.append(out / name)
    return written


def fresh_path(path: Path) -> Path:
    """``path`` when it does not exist, else ``stem-2.ext``, ``stem-3.ext``, ... (screenshots)."""
    n = 2
    candidate = path
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
        n += 1
    return candidate


# -- output directories ---------------------------------------------------------------


def _run_summary(s: Mapping[str, Any]) -> bool:
    return "kind" not in s and {"scenario", "seed", "filter", "steps", "version"} <= s.keys()


def _mc_summary(s: Mapping[str, Any]) -> bool:
    return s.get("kind") == "monte_carlo" and "version" in s


def _compare_index(s: Mapping[str, Any]) -> bool:
    by = s.get("written_by")
    return isinstance(by, str) and by.startswith(MARK)


@dataclass(frozen=True)
class OutputKind:
    """A kind of output directory: how to recognise one and which files are its own.

    ``index`` is the file that says what the directory is; ``recognise`` checks its
    JSON; ``own`` are the names this kind writes (its files only, never folders).
    ``note_kept``: say (a warning) what else the directory holds when it is rewritten
    (a comparison's root holds its records, which say so themselves). ``code``: it
    carries the modules of models named ``module:Class`` (``<module>.py`` files, written
    when the scenario names them; never removed, as a stale one may be the user's).
    """

    name: str
    index: str
    recognise: Callable[[Mapping[str, Any]], bool]
    own: frozenset[str]
    note_kept: bool = True
    code: bool = False

    def owns(self, name: str) -> bool:
        return name in self.own or (self.code and name.endswith(".py"))


RUN = OutputKind(
    "a run record",
    "summary.json",
    _run_summary,
    frozenset(
        {"scenario.toml", "steps.csv", "summary.json", "smoothed.csv", "particles.npz"}
        | {"map.csv", "map_trace.csv", "smoothed_map.csv"}  # a SLAM run's map
        | set(DATA_FILES.values())  # a data run's files, carried so that it reruns
    ),
    code=True,
)
MONTE_CARLO = OutputKind(
    "a Monte Carlo record",
    "summary.json",
    _mc_summary,
    frozenset(
        {"scenario.toml", "summary.json", "results.npz", "anees.png", "anis.png", "rmse.png"}
        | {"anees-map.png"}  # a SLAM batch's
    ),
    code=True,
)
COMPARISON = OutputKind(
    "a comparison",
    "compare.json",
    _compare_index,
    frozenset({"compare.json", "compare.md"}),
    note_kept=False,
)
IMPORT = OutputKind(
    "an imported data set",
    "import.json",
    lambda s: s.get("kind") == "import" and str(s.get("written_by", "")).startswith(MARK),
    frozenset({"import.json", "scenario.toml", "hidden-ids.toml", *DATA_FILES.values()}),
)
SWEEP = OutputKind(
    "a sweep",
    "summary.json",
    lambda s: s.get("kind") == "sweep" and str(s.get("written_by", "")).startswith(MARK),
    frozenset({"summary.json", "sweep.csv", "anees.png", "rmse.png"}),
    note_kept=False,  # its cells/ folder holds the cells' Monte Carlo records
)
KINDS = (RUN, MONTE_CARLO, COMPARISON, IMPORT, SWEEP)


def kind_of(path: Path) -> OutputKind | None:
    """The kind of output directory ``path`` holds, recognised by its index file."""
    for kind in KINDS:
        index = path / kind.index
        if not index.is_file():
            continue
        try:
            data = json.loads(index.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and kind.recognise(data):
            return kind
    return None


def check_dir(out: Path | str, kind: OutputKind) -> bool:
    """Fail early (before long work) when ``out`` could not receive an output of ``kind``.

    Returns whether ``out`` already exists (as an empty directory or one of ``kind``).
    RecordError, one line, naming what is in the way otherwise.
    """
    out = Path(out)
    expected = f"expected a new directory or {kind.name}"
    if out.exists():
        if not out.is_dir():
            raise RecordError(f"--out {out}: {expected}, got a file")
        entries = _entries(out)
        if entries:
            found = kind_of(out)
            if found is None:
                raise RecordError(
                    f"--out {out}: {expected}, got a directory holding "
                    f"{_what_is_in_the_way(entries)} (beliefsim did not write it)"
                )
            if found is not kind:
                raise RecordError(f"--out {out}: {expected}, got {found.name}")
        _check_parent(out / "x", "--out")
        return True
    _check_parent(out, "--out")
    return False


def kept_entries(out: Path | str, kind: OutputKind) -> list[str]:
    """What ``out`` holds besides the files of ``kind`` (kept when it is rewritten)."""
    out = Path(out)
    if not out.is_dir():
        return []
    return sorted(e for e in _entries(out) if not kind.owns(e) and not e.startswith("."))


def write_dir(out: Path | str, files: Mapping[str, str | bytes], kind: OutputKind) -> Path:
    """Make ``out`` an output of ``kind`` holding ``files`` (name -> content).

    A new directory appears whole (built beside it, then renamed). In an existing
    one (empty, or of the same kind) each file is replaced by a rename, the index
    last, and the kind's own files that ``files`` lacks are removed; nothing else
    there is touched. RecordError (one line, naming --out) when that could lose a
    file beliefsim did not write.
    """
    out = Path(out)
    unknown = {n for n in files if not kind.owns(n)}
    if unknown:  # a programming error, not a user's: every name a kind writes is listed
        raise ValueError(f"{kind.name} does not own {sorted(unknown)}")
    data = {n: c.encode("utf-8") if isinstance(c, str) else c for n, c in files.items()}
    exists = check_dir(out, kind)
    parent = out.parent if str(out.parent) else Path(".")
    if not exists:
        return _write_new_dir(out, parent, data)
    kept = kept_entries(out, kind) if kind.note_kept else []
    if kept:
        from beliefsim import _log

        _log.get(__name__).warning(
            "--out %s: kept %s as they were (not part of %s)",
            out,
            _what_is_in_the_way(kept),
            kind.name,
        )
    order = sorted(data, key=lambda n: n == kind.index)  # the index file last
    tmps: dict[str, Path] = {}
    try:
        for name in order:
            tmps[name] = _fresh_name(out, name, ".tmp", mkdir=False)
            _write_bytes(tmps[name], data[name])
        for name in order:
            os.replace(tmps.pop(name), out / name)
        for stale in kind.own - set(data):
            if (out / stale).is_file():
                (out / stale).unlink()
    except OSError as e:
        raise RecordError(f"--out {out}: cannot write there: {e.strerror or e}") from None
    finally:
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)
    return out


def _write_new_dir(out: Path, parent: Path, data: Mapping[str, bytes]) -> Path:
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh_name(parent, out.name, ".tmp", mkdir=True)
    except OSError as e:
        raise RecordError(f"--out {out}: cannot write there: {e.strerror or e}") from None
    try:
        for name, content in data.items():
            _write_bytes(tmp / name, content)
        os.rename(tmp, out)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise RecordError(f"--out {out}: cannot write there: {e.strerror or e}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
