"""Record this CPU kind's digests of the golden files (tests/test_golden.py).

    .venv/bin/python tests/golden/record_digests.py "why the bytes changed"

Runs the golden commands, and for each file writes this kind's digest into
records.json. A file whose bytes differ from the digest this kind had was changed
by the code, so the other kinds' digests of it are stale and dropped (the number
check of tests/golden/values/ still holds them there) and the reason is noted; a
kind that had no digest for a file just gets one. Say why in a decision record.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))

from beliefsim.cli import main  # noqa: E402
from test_golden import COMMANDS, cpu_kind  # noqa: E402


def record(reason: str) -> list[str]:
    """Write this kind's digests into records.json; returns the files the code changed."""
    doc = json.loads((HERE / "records.json").read_text(encoding="utf-8"))
    kind = cpu_kind()
    mine = doc["digests"].setdefault(kind, {})
    names = sorted({rel for d in doc["digests"].values() for rel in d})
    changed = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in COMMANDS.items():
            if main([*args, "--out", str(Path(tmp) / name)]) != 0:
                raise SystemExit(f"{name}: the command failed")
        for rel in names:
            digest = hashlib.sha256((Path(tmp) / rel).read_bytes()).hexdigest()
            if rel in mine and mine[rel] != digest:
                changed.append(rel)
                for other, d in doc["digests"].items():
                    if other != kind:
                        d.pop(rel, None)
                doc.setdefault("changed_on_purpose", {})[rel] = reason
            mine[rel] = digest
    text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
    (HERE / "records.json").write_text(text, encoding="utf-8")
    return changed


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    for rel in record(sys.argv[1]):
        print(f"changed: {rel}")
