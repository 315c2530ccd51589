"""`beliefsim report`: one self-contained HTML file (figures embedded) and Markdown beside it.

From run records (one, or several over the same truth, side by side) or from a
Monte Carlo record. Every number comes from the records: summary.json, the
arrays of steps.csv, or results.npz. The document model and its renderings are
in ``report.document``, the run records' report in ``report.runs``, the Monte
Carlo record's in ``report.mc``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from beliefsim.errors import RecordError
from beliefsim.record.outputs import check_file, write_into
from beliefsim.reporting.document import Section, to_html, to_markdown
from beliefsim.reporting.mc import build_mc
from beliefsim.reporting.runs import build_runs
from beliefsim.reporting.sweep import build_sweep, is_sweep


def _is_mc(path: Path) -> bool:
    return (path / "results.npz").is_file()


def build(paths: Sequence[str | Path], quiet: bool = True) -> tuple[str, list[Section]]:
    """The title and sections of the report of the records at ``paths``."""
    ps = [Path(p) for p in paths]
    if not ps:
        raise RecordError("report: expected at least one record directory")
    for p in ps:
        if not p.is_dir():
            raise RecordError(f"{p}: expected a run record directory, got no such directory")
    if any(is_sweep(p) for p in ps):
        if len(ps) != 1:
            raise RecordError(f"{ps[0]}: a sweep is reported alone")
        return build_sweep(ps[0])
    if any(_is_mc(p) for p in ps):
        if len(ps) != 1:
            raise RecordError(f"{ps[0]}: a Monte Carlo record is reported alone")
        return build_mc(ps[0])
    return build_runs(ps, quiet)


def figure_names(paths: Sequence[str | Path]) -> list[str]:
    """The files the report of ``paths`` puts in its figure folder (checked before work)."""
    if len(paths) == 1 and is_sweep(Path(paths[0])):
        return ["anees.png", "rmse.png"]
    if len(paths) == 1 and _is_mc(Path(paths[0])):
        return [f"{n}.png" for n in ("anees", "anis", "rmse", "anees-map")]
    from beliefsim.viz.plots import FIGURES

    extra = ["map.png"]  # a SLAM record's (viz/maps.py)
    return (
        [f"{n}.png" for n in [*FIGURES]] + extra + [f"updates-{i}.png" for i in range(len(paths))]
    )


def write_report(paths: Sequence[str | Path], out: str | Path, quiet: bool = True) -> list[Path]:
    """Write out (HTML), out with .md beside it, and the Markdown's figures; atomically each.

    Nothing is overwritten that beliefsim did not write (record/outputs.py); every
    target is checked before the report is built.
    """
    out = Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise RecordError(f"--out {out}: expected a file name ending in .html, got {out.name!r}")
    fig_dir = out.parent / f"{out.stem}_figures"
    for path in (out, out.with_suffix(".md"), *(fig_dir / n for n in figure_names(paths))):
        check_file(path)
    title, sections = build(paths, quiet)
    md = to_markdown(title, sections, fig_dir.name)
    page = to_html(title, sections)
    figures = {name: png for sec in sections for name, png in sec.figures}
    if not set(figures) <= set(figure_names(paths)):  # what was checked is what is written
        raise ValueError(f"report figures {sorted(figures)} not all in figure_names")
    written = write_into(figures, fig_dir)
    written += write_into(
        {out.name: page.encode("utf-8"), out.with_suffix(".md").name: md.encode("utf-8")},
        out.parent,
    )
    return written
