"""The records and Monte Carlo results of the presets: byte for byte on a CPU of the
kind their digests were written on, and to 1e-12 everywhere.

tests/golden/records.json holds, per kind of CPU, the SHA-256 of every file the
commands below write: numpy picks its sin, cos, arctan2 and BLAS kernels by what
the CPU offers (SVML on AVX-512), so the same code writes other last bits on
another kind of CPU (decision 0015). A file must match the digest of the kind this
test runs on; a kind with no digest for a file (a change that moved the last bits
was recorded on one kind of machine only) is held to the numbers alone.

tests/golden/values/ holds the numbers those files held at commit 00a91e3, before
the filters were written once on a stack (decision 0017): every float of every
CSV and JSON file must stay within 1e-12 (relative, with a 1e-14 floor) of them,
every other cell the same, on every machine. So a change that reorders arithmetic may move the last
bits (and then records new digests, said in a decision record), but no number.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import json
import math
from pathlib import Path

import pytest

_DIR = Path(__file__).parent / "golden"
_FILE = json.loads((_DIR / "records.json").read_text(encoding="utf-8"))

COMMANDS = {
    "q1": ["run", "q1", "--seed", "7"],
    "q2a": ["run", "q2a", "--seed", "7"],
    "q2b": ["run", "q2b", "--seed", "7"],
    "q2a-smooth": ["run", "q2a", "--seed", "3", "--smooth"],
    "q2b-ukf": ["run", "q2b", "--seed", "7", "--filter", "ukf"],
    "q2b-pf": ["run", "q2b", "--seed", "7", "--filter", "pf", "--set", "filter.particles=300"],
    "mc-q1": ["mc", "q1", "--runs", "1000", "--seed", "0", "--engine", "numpy", "--quiet"],
    "mc-q2b": ["mc", "q2b", "--runs", "1000", "--seed", "0", "--engine", "numpy", "--quiet"],
}

#: The distance every number keeps from its reference value: relative, plus an absolute
#: floor for the entries a cancellation leaves small (a covariance's off-diagonal carries
#: the round-off of its diagonal: 1.2e-16 on a P_x_theta of 8.7e-5 here).
RTOL = 1e-12
ATOL = 1e-14


def cpu_kind() -> str:
    """ "avx512" where numpy dispatches to its AVX-512 (SVML) loops, else "without_avx512"."""
    from numpy._core._multiarray_umath import __cpu_features__

    return "avx512" if __cpu_features__.get("AVX512_SKX") else "without_avx512"


def _close(a: str, b: str) -> bool:
    """Two cells: the same text, or floats within RTOL (relative) + ATOL of each other,
    NaN equal to NaN."""
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return False
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    return abs(x - y) <= RTOL * max(abs(x), abs(y)) + ATOL


def _leaves(doc: object, path: str = "") -> list[tuple[str, object]]:
    if isinstance(doc, dict):
        return [leaf for k in sorted(doc) for leaf in _leaves(doc[k], f"{path}.{k}")]
    if isinstance(doc, list):
        return [leaf for i, v in enumerate(doc) for leaf in _leaves(v, f"{path}[{i}]")]
    return [(path, doc)]


def assert_same_numbers(rel: str, got: bytes, ref: bytes) -> None:
    """Every cell of a CSV (every leaf of a JSON file) as in ``ref``, floats to RTOL."""
    if rel.endswith(".json"):
        a = _leaves(json.loads(got))
        b = _leaves(json.loads(ref))
        assert [p for p, _ in a] == [p for p, _ in b], f"{rel}: other keys"
        for (p, x), (_, y) in zip(a, b, strict=True):
            if isinstance(x, float | int) and isinstance(y, float | int):
                assert _close(repr(x), repr(y)), f"{rel}{p}: {x!r} vs {y!r}"
            elif p not in (".version", ".beliefsim_version"):
                assert x == y, f"{rel}{p}: {x!r} vs {y!r}"
        return
    rows_a = list(csv.reader(io.StringIO(got.decode())))
    rows_b = list(csv.reader(io.StringIO(ref.decode())))
    assert rows_a[0] == rows_b[0], f"{rel}: other columns"
    assert len(rows_a) == len(rows_b), f"{rel}: {len(rows_a)} rows, expected {len(rows_b)}"
    for i, (ra, rb) in enumerate(zip(rows_a, rows_b, strict=True)):
        for h, x, y in zip(rows_a[0], ra, rb, strict=True):
            assert _close(x, y), f"{rel} row {i} {h}: {x} vs {y}"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_same_commands_write_the_same_numbers_and_bytes(cli, tmp_path: Path, name: str) -> None:
    out = tmp_path / name
    r = cli(*COMMANDS[name], "--out", str(out))
    assert r.code == 0, r.err
    digests = _FILE["digests"][cpu_kind()]
    files = sorted(k for k in _FILE["digests"]["without_avx512"] if k.startswith(f"{name}/"))
    assert files, name
    for rel in files:
        got = (tmp_path / rel).read_bytes()
        values = _DIR / "values" / f"{rel}.gz"
        if values.exists():
            assert_same_numbers(rel, got, gzip.decompress(values.read_bytes()))
        if rel in digests:
            digest = hashlib.sha256(got).hexdigest()
            assert digest == digests[rel], f"{rel} changed its bytes ({digest})"


def test_the_number_check_catches_a_change_in_the_11th_digit() -> None:
    """The 1e-12 check is not vacuous: a last-bits change passes, 1e-11 does not (nor
    1e-8 in a JSON)."""
    ref = b"k,x\n1,0.1\n"
    assert_same_numbers("a.csv", b"k,x\n1,0.10000000000000002\n", ref)
    with pytest.raises(AssertionError, match="row 1 x"):
        assert_same_numbers("a.csv", b"k,x\n1,0.10000000001\n", ref)
    with pytest.raises(AssertionError, match="row 1 x"):  # a small entry: 1e-7 relative
        assert_same_numbers("a.csv", b"k,x\n1,1.0000001e-6\n", b"k,x\n1,1e-6\n")
    with pytest.raises(AssertionError, match=r"\.rmse"):
        assert_same_numbers("a.json", b'{"rmse": 1.00000001}', b'{"rmse": 1.0}')
