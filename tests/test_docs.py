"""The documentation site builds (mkdocs, strict), every ``beliefsim.`` name the public
docstrings mention exists, their examples run (doctest), the README's code runs and its
links resolve."""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import beliefsim
from beliefsim import api
from conftest import doc_pages

PUBLIC = [api, beliefsim, importlib.import_module("beliefsim.errors")]


def _docstrings() -> list[tuple[str, str]]:
    out = []
    for mod in PUBLIC:
        out.append((mod.__name__, mod.__doc__ or ""))
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            out.append((f"{mod.__name__}.{name}", inspect.getdoc(obj) or ""))
            for attr, member in inspect.getmembers(obj):
                if (
                    not attr.startswith("_")
                    and inspect.getdoc(member)
                    and (inspect.isfunction(member) or isinstance(member, property))
                ):
                    out.append((f"{mod.__name__}.{name}.{attr}", inspect.getdoc(member) or ""))
    return out


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for p in parts[cut:]:
                obj = getattr(obj, p)
        except AttributeError:
            return False
        return True
    return False


def test_every_beliefsim_name_in_a_public_docstring_exists() -> None:
    bad = []
    for where, doc in _docstrings():
        for ref in re.findall(r"\bbeliefsim(?:\.[A-Za-z_][A-Za-z0-9_]*)+", doc):
            if not _resolves(ref.rstrip(".")):
                bad.append(f"{where}: {ref}")
    assert not bad, "broken references:\n" + "\n".join(bad)


def test_the_public_docstrings_examples_run() -> None:
    for mod in (api,):
        result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0


def test_the_docs_site_builds_strictly_with_the_api_reference_and_the_tutorials(
    tmp_path: Path,
) -> None:
    """``make docs``: mkdocs in strict mode (a broken page link, anchor or reference of
    mkdocstrings fails it), every public name of the API in its reference page, every
    notebook rendered as a page."""
    root = Path(__file__).parents[1]
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=root, capture_output=True, text=True, timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    page = (tmp_path / "reference" / "api.html").read_text(encoding="utf-8")
    for name in api.__all__:  # the literal types are documented where they are defined
        ids = (f'id="beliefsim.api.{name}"', f'id="beliefsim.api.names.{name}"')
        assert any(i in page for i in ids), name
    for name in ("EKF", "Belief", "python_motion", "DiffDrive"):
        assert name in page, name
    for nb in sorted((root / "notebooks").glob("*.ipynb")):
        assert (tmp_path / "tutorials" / f"{nb.stem}.html").is_file(), nb.name
    assert (tmp_path / "index.html").is_file()


def test_the_readmes_python_block_runs(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    text = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)\n```", text, re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        namespace: dict[str, object] = {}
        exec(compile(block, "README.md", "exec"), namespace)
    verdict = namespace["mc"].summary["verdict"]["verdict"]  # type: ignore[attr-defined]
    assert verdict in ("consistent", "overconfident", "underconfident")


def test_the_readme_stays_short() -> None:
    """What a newcomer needs in the first ten minutes; the reference lives in docs/."""
    lines = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) < 250, len(lines)


def test_every_relative_link_of_the_readme_and_the_docs_resolves() -> None:
    """The README referred to a SPEC and a seeds folder that are not in the repository;
    every relative link (and its #anchor, a heading of the target) must exist here."""
    import re

    root = Path(__file__).parents[1]
    pages = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "shared/" not in text, page
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue  # a web address
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            assert file.exists(), f"{page.name}: {target}"
            if anchor and file.suffix == ".md":
                heads = re.findall(r"^#+ (.+)$", file.read_text(encoding="utf-8"), re.M)
                slugs = {
                    re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-") for h in heads
                }
                assert anchor in slugs, f"{page.name}: {target}"


def test_the_readmes_first_ten_minutes_run_as_written(tmp_path: Path) -> None:
    """Each line of the README's "A first ten minutes" block, in bash, in an empty folder,
    with the venv's bin first on PATH (as `source .venv/bin/activate` puts it); the one
    line that opens a window is left out (the window has tests of its own, under Xvfb)."""
    text = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    block = text.split("A first ten minutes:", 1)[1].split("```sh\n", 1)[1].split("\n```", 1)[0]
    lines = [ln.split("  #", 1)[0].strip() for ln in block.splitlines()]
    lines = [ln for ln in lines if ln and not re.fullmatch(r"beliefsim animate \S+", ln)]
    assert len(lines) >= 12
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for line in lines:
        r = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=300)  # fmt: skip
        assert r.returncode == 0, f"{line}\n{r.stderr[-2000:]}"
    assert (tmp_path / "out" / "q2b" / "report.html").is_file()
    assert (tmp_path / "out" / "q2b" / "steps.csv").read_bytes() == (
        tmp_path / "out" / "q2b-again" / "steps.csv"
    ).read_bytes()


#: docs lines a test cannot run as written, and why (each is run elsewhere or needs a person)
_NOT_HERE = (
    (r"^make ", "make demo and make test are what CI itself runs"),
    (r"--animate\b|^beliefsim (animate|drive) (?!.*--save)", "opens a window (tested under Xvfb)"),
    (r"^python -m beliefsim \.\.\.", "stands for any command"),
    (r"^beliefsim run examples/victoria-park/data", "50 s here; tests/test_victoria.py and "
     "test_readme.py run these files"),
    (r"--save \S+\.(mp4|gif)", "15-30 s of encoding q2b here; tests/test_animation.py writes a "
     "GIF and an MP4 and reads their frames back"),
)  # fmt: skip


def _doc_shell_lines() -> list[tuple[str, str]]:
    """(page, line) for every line of every sh block of the docs pages (the README's
    first ten minutes has its own test), comments cut, continuation-free."""
    out: list[tuple[str, str]] = []
    for page in doc_pages():
        if page.name == "README.md":
            continue
        text = page.read_text(encoding="utf-8")
        for block in re.findall(r"```(?:sh|bash)\n(.*?)\n```", text, flags=re.S):
            for raw in block.splitlines():
                line = raw.split("  #", 1)[0].strip()
                if line and not line.startswith("#"):
                    out.append((page.name, line))
    return out


#: the pages with shell blocks (each runs in its own folder, so xdist can spread them)
_SHELL_PAGES = ("commands.md", "build-the-map.md")


@pytest.mark.parametrize("page", _SHELL_PAGES)
def test_every_shell_line_of_the_docs_runs(page: str, tmp_path: Path) -> None:
    """Every command of a page's shell blocks, in order, in bash, in an empty folder that
    sees the repository's examples/ (as a user in a clone would), with the venv first on
    PATH and HOME in the folder (a completion script lands there, not in yours). Batch
    sizes are capped at 2 runs (this checks that each command works as written, not how
    long a big batch takes: bench/ does that). Lines that cannot run here are named in
    _NOT_HERE with the reason."""
    root = Path(__file__).parents[1]
    (tmp_path / "examples").symlink_to(root / "examples")
    (tmp_path / ".local" / "share" / "bash-completion" / "completions").mkdir(parents=True)
    env = {**os.environ, "HOME": str(tmp_path),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}  # fmt: skip
    every = _doc_shell_lines()
    assert {p for p, _ in every} == set(_SHELL_PAGES)  # a new page's lines need a case here
    lines = [line for p, line in every if p == page]
    ran = 0
    for line in lines:
        if any(re.search(pat, line) for pat, _ in _NOT_HERE):
            continue
        cmd = re.sub(r"--runs (\d+)", lambda m: f"--runs {min(int(m.group(1)), 2)}", line)
        r = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=600)  # fmt: skip
        assert r.returncode == 0, f"{page}: {line}\n{r.stderr[-2000:]}"
        ran += 1
    assert ran >= len(lines) - {"commands.md": 9, "build-the-map.md": 2}[page]  # _NOT_HERE's
    if page == "commands.md":
        assert (tmp_path / "out" / "q1" / "steps.csv").read_bytes() == (
            tmp_path / "out" / "q1-again" / "steps.csv"
        ).read_bytes()
        assert (
            (tmp_path / ".local" / "share" / "bash-completion" / "completions" / "beliefsim")
            .stat()
            .st_size
        )
