"""A tiny document model rendered to one self-contained HTML page and to Markdown.

Blocks: :class:`Para`, :class:`Table`, :class:`Figure`; a :class:`Section` holds blocks. Figures
are matplotlib figures saved as PNG files beside the page and embedded in the HTML as base64
data URIs, so the page needs no network and no scripts.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path

from rrr_drake.io import atomic_write_bytes, atomic_write_text


@dataclass(frozen=True)
class Para:
    text: str
    css: str = ""


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""
    #: indices of rows to show as failed (red)
    failed_rows: tuple[int, ...] = ()
    #: render folded (HTML <details>, which needs no script) under this summary line
    folded: str = ""


@dataclass(frozen=True)
class Figure:
    name: str  # file name, e.g. "b_4rrr-paper.png"
    png: bytes
    caption: str


@dataclass(frozen=True)
class Link:
    href: str
    text: str


@dataclass
class Section:
    id: str
    title: str
    blocks: list = field(default_factory=list)


def figure_png(fig, *, dpi: int = 110) -> bytes:
    """PNG bytes of a matplotlib figure (closed afterwards)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #345}h2{border-bottom:1px solid #ccc;margin-top:2em}
table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}
th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eef}
td:first-child,th:first-child{text-align:left}
tr.fail td{background:#fdd;color:#900}
.banner-fail{background:#c00;color:#fff;padding:0.8em 1em;font-weight:bold;border-radius:4px}
.banner-pass{background:#2a7;color:#fff;padding:0.8em 1em;font-weight:bold;border-radius:4px}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:0.85em;color:#555}
nav ul{columns:2}code{background:#f4f4f4;padding:0 3px}
"""


def render_html(title: str, banner: Para | None, sections: list[Section]) -> str:
    out = [
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    if banner is not None:
        out.append(f"<div class='{banner.css}'>{html.escape(banner.text)}</div>")
    out.append("<nav><ul>")
    out += [f"<li><a href='#{s.id}'>{html.escape(s.title)}</a></li>" for s in sections]
    out.append("</ul></nav>")
    for s in sections:
        out.append(f"<section id='{s.id}'><h2>{html.escape(s.title)}</h2>")
        for b in s.blocks:
            out.append(_html_block(b))
        out.append("</section>")
    out.append("</body></html>\n")
    return "\n".join(out)


def _html_block(b) -> str:
    if isinstance(b, Para):
        cls = f" class='{b.css}'" if b.css else ""
        return f"<p{cls}>{html.escape(b.text)}</p>"
    if isinstance(b, Link):
        return f"<p><a href='{html.escape(b.href)}'>{html.escape(b.text)}</a></p>"
    if isinstance(b, Table):
        rows = []
        for k, r in enumerate(b.rows):
            cls = " class='fail'" if k in b.failed_rows else ""
            rows.append(
                f"<tr{cls}>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
            )
        cap = f"<caption>{html.escape(b.caption)}</caption>" if b.caption else ""
        head = "".join(f"<th>{html.escape(h)}</th>" for h in b.header)
        table = f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        if b.folded:
            return f"<details><summary>{html.escape(b.folded)}</summary>{table}</details>"
        return table
    if isinstance(b, Figure):
        data = base64.b64encode(b.png).decode("ascii")
        return (
            f"<figure><img alt='{html.escape(b.caption)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{html.escape(b.caption)}</figcaption></figure>"
        )
    raise TypeError(type(b))


def _md_cell(c) -> str:
    """A Markdown table cell: pipes escaped, line breaks flattened."""
    return str(c).replace("|", "\\|").replace("\n", " ")


def render_markdown(title: str, banner: Para | None, sections: list[Section]) -> str:
    out = [f"# {title}", ""]
    if banner is not None:
        out += [f"**{banner.text}**", ""]
    for s in sections:
        out += [f"## {s.title}", ""]
        for b in s.blocks:
            if isinstance(b, Para):
                out += [b.text, ""]
            elif isinstance(b, Link):
                out += [f"[{b.text}]({b.href})", ""]
            elif isinstance(b, Table):
                if b.caption:
                    out += [f"*{b.caption}*", ""]
                out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
                out.append("|" + "---|" * len(b.header))
                for k, r in enumerate(b.rows):
                    cells = [_md_cell(c) for c in r]
                    if k in b.failed_rows:
                        cells[0] = f"**FAIL** {cells[0]}"
                    out.append("| " + " | ".join(cells) + " |")
                out.append("")
            elif isinstance(b, Figure):
                out += [f"![{b.caption}]({b.name})", ""]
    return "\n".join(out) + "\n"


def write_document(
    out_dir: Path, title: str, banner: Para | None, sections: list[Section]
) -> list[Path]:
    """Write index.html, report.md and every figure PNG into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for s in sections:
        for b in s.blocks:
            if isinstance(b, Figure):
                atomic_write_bytes(out_dir / b.name, b.png)
                written.append(out_dir / b.name)
    atomic_write_text(out_dir / "report.md", render_markdown(title, banner, sections))
    atomic_write_text(out_dir / "index.html", render_html(title, banner, sections))
    return written + [out_dir / "report.md", out_dir / "index.html"]
