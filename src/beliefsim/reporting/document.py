"""The report's document model (tables, sections) and its HTML and Markdown renderings.

Tables carry ids (``summary``, ``updates-<i>``, ``update-stats-<i>``,
``steady-state``, ``verdict``, ``state-verdict``, ``mc``) and each numeric cell its
exact value in ``data-value``, so a test can parse them.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field

from beliefsim._version import __version__
from beliefsim.record.outputs import MARK_TEXT

Cell = str | float | int | None


@dataclass
class Table:
    id: str
    caption: str
    header: list[str]
    rows: list[list[Cell]] = field(default_factory=list)


@dataclass
class Section:
    title: str
    text: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str, bytes]] = field(default_factory=list)  # (file name, png)


def _fmt(v: Cell) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
            return f"{v:.4e}"
        return f"{v:.4g}"
    return str(v)


# --------------------------------------------------------------------------- sections


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.85em}
caption{text-align:left;font-weight:600;padding:.3em 0}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right;white-space:nowrap}
th{background:#f3f3f3;position:sticky;top:0}
td:first-child,th:first-child{text-align:left}
.scroll{max-height:75vh;overflow:auto}img{max-width:100%;border:1px solid #eee;margin:.5em 0}
footer{color:#777;font-size:.8em;margin-top:3em}
"""


def _html_table(t: Table) -> str:
    out = [
        f'<div class="scroll"><table id="{html.escape(t.id)}">'
        f"<caption>{html.escape(t.caption)}</caption>"
    ]
    out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in t.header) + "</tr>")
    for row in t.rows:
        cells = []
        for v in row:
            if isinstance(v, float) and not isinstance(v, bool):
                cells.append(f'<td data-value="{v!r}">{html.escape(_fmt(v))}</td>')
            elif isinstance(v, int) and not isinstance(v, bool):
                cells.append(f'<td data-value="{v}">{v}</td>')
            else:
                cells.append(f"<td>{html.escape(_fmt(v))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table></div>")
    return "\n".join(out)


def to_html(title: str, sections: list[Section]) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta name="generator" content="{MARK_TEXT}">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    for sec in sections:
        parts.append(f"<h2>{html.escape(sec.title)}</h2>")
        for para in sec.text:
            esc = html.escape(para)
            # **bold** and `code` from the Markdown-flavoured text
            while "**" in esc:
                esc = esc.replace("**", "<strong>", 1).replace("**", "</strong>", 1)
            while esc.count("`") >= 2:
                esc = esc.replace("`", "<code>", 1).replace("`", "</code>", 1)
            parts.append(f"<p>{esc}</p>")
        for t in sec.tables:
            parts.append(_html_table(t))
        for name, png in sec.figures:
            data = base64.b64encode(png).decode("ascii")
            parts.append(
                f'<figure><img alt="{html.escape(name)}" '
                f'src="data:image/png;base64,{data}"></figure>'
            )
    parts.append(
        f"<footer>beliefsim {__version__}: every number above comes from the records.</footer>"
    )
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def to_markdown(title: str, sections: list[Section], figure_dir: str) -> str:
    lines = [f"# {title}", ""]
    for sec in sections:
        lines += [f"## {sec.title}", ""]
        for para in sec.text:
            lines += [para, ""]
        for t in sec.tables:
            lines += [f"**{t.caption}**", ""]
            lines.append("| " + " | ".join(t.header) + " |")
            lines.append("|" + "---|" * len(t.header))
            for row in t.rows:
                lines.append("| " + " | ".join(_fmt(v).replace("|", "\\|") for v in row) + " |")
            lines.append("")
        for name, _ in sec.figures:
            lines += [f"![{name}]({figure_dir}/{name})", ""]
    lines.append(MARK_TEXT)
    return "\n".join(lines) + "\n"
