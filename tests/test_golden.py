"""The records and Monte Carlo results of the presets, byte for byte as before the
restructuring (issue 12: "keep every number the same").

tests/golden/records-330c277.json holds the SHA-256 of every file these commands
wrote at commit 330c277, before the floors, the file splits and the batched
UKF. The same commands must write the same bytes now.

numpy picks its sin, cos, arctan2 and BLAS kernels by what the CPU offers (SVML
on AVX-512), so some files end in other last bits on a CPU without AVX-512: the
file also holds those files' digests from such a machine, written by code whose
bytes on AVX-512 were the recorded ones (decision 0015). A file must match one.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

_FILE = json.loads(
    (Path(__file__).parent / "golden" / "records-330c277.json").read_text(encoding="utf-8")
)
GOLDEN = _FILE["sha256"]
#: The digests of the files whose bytes differ on a CPU without AVX-512.
WITHOUT_AVX512 = _FILE["sha256_without_avx512"]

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


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_same_commands_write_the_same_bytes_as_before(cli, tmp_path: Path, name: str) -> None:
    out = tmp_path / name
    r = cli(*COMMANDS[name], "--out", str(out))
    assert r.code == 0, r.err
    files = {k: v for k, v in GOLDEN.items() if k.startswith(f"{name}/")}
    assert files, name
    for rel, digest in files.items():
        got = hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest()
        assert got in (digest, WITHOUT_AVX512.get(rel)), f"{rel} changed"
