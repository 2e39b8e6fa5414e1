"""Self-contained HTML pages of the reports: a sortable table and figures, no network needed.

Every page is one file: the style and the table-sorting script are inline, figures are inline
``data:image/png;base64`` images (or relative links to local files), so a page opens from disk
anywhere, offline. A table with class ``sortable`` sorts by a column when its header is clicked
(again: the other way); each cell's ``data-sort`` holds the sort key (a number sorts
numerically; empty cells stay at the end in either direction).
"""
from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPORT_HTML = "report.html"

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table.sortable { border-collapse: collapse; font-size: 0.9em; }
table.sortable th, table.sortable td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: right; }
table.sortable th { background: #eee; cursor: pointer; user-select: none; }
table.sortable th[data-dir="asc"]::after { content: " \\25B2"; }
table.sortable th[data-dir="desc"]::after { content: " \\25BC"; }
table.sortable td.text { text-align: left; }
tr.failed td { background: #ffe0e0; }
td.level-WARN { background: #ffd27a; } td.level-ALARM { background: #ff8a8a; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
"""

_SCRIPT = """
document.querySelectorAll('table.sortable').forEach(function (table) {
  table.querySelectorAll('thead th').forEach(function (th, col) {
    th.addEventListener('click', function () {
      var asc = th.dataset.dir !== 'asc';
      table.querySelectorAll('thead th').forEach(function (o) { delete o.dataset.dir; });
      th.dataset.dir = asc ? 'asc' : 'desc';
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = a.cells[col].dataset.sort, y = b.cells[col].dataset.sort;
        if (x === y) { return 0; }
        if (x === '') { return 1; }
        if (y === '') { return -1; }
        var nx = Number(x), ny = Number(y), c;
        if (!isNaN(nx) && !isNaN(ny)) { c = nx - ny; } else { c = x < y ? -1 : 1; }
        return asc ? c : -c;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""


@dataclass(frozen=True)
class Column:
    """A table column: key in the row dicts, header label, text (left-aligned, sorted as
    text) or numeric, a number format for floats, an optional link: key of the row holding the
    href."""

    key: str
    label: str
    text: bool = False
    fmt: str = "{:.6g}"
    link: str | None = None


def esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _sort_key(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _shown(value: Any, col: Column) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, float):
        return col.fmt.format(value + 0.0)  # + 0.0: no "-0"
    return str(value)


def sortable_table(columns: Sequence[Column], rows: Sequence[dict[str, Any]], *, table_id: str,
                   row_class: str | None = None) -> str:
    """A <table class="sortable"> of `rows` (dicts) in the given order. row_class: key of a
    row value used as the row's CSS class (e.g. "failed")."""
    head = "".join(f"<th>{esc(c.label)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = []
        for c in columns:
            value = row.get(c.key)
            shown = esc(_shown(value, c))
            if c.link and row.get(c.link):
                shown = f'<a href="{esc(row[c.link])}">{shown}</a>'
            classes = ["text"] if c.text else []
            if c.key == "level":
                classes.append(f"level-{esc(value)}")
            cls = f' class="{" ".join(classes)}"' if classes else ""
            cells.append(f'<td{cls} data-sort="{esc(_sort_key(value))}">{shown}</td>')
        rc = row.get(row_class) if row_class else None
        cls = f' class="{esc(rc)}"' if rc else ""
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    return (f'<table class="sortable" id="{esc(table_id)}"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


def figure(path: Path, caption: str, *, inline: bool = True, relative_to: Path | None = None) -> str:
    """A <figure> with the PNG at `path`: inline (base64) or a relative link."""
    if inline:
        src = "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")
    else:
        src = str(Path(path).relative_to(relative_to)) if relative_to is not None else Path(path).name
    return (f'<figure><img src="{esc(src)}" alt="{esc(caption)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def page(title: str, sections: Sequence[str]) -> str:
    """A whole HTML document: the title, the sections (HTML) in order, the inline style and
    sorting script."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{_STYLE}</style></head><body>"
            f"<h1>{esc(title)}</h1>{''.join(sections)}<script>{_SCRIPT}</script></body></html>\n")


def write_page(path: Path, title: str, sections: Sequence[str]) -> Path:
    path.write_text(page(title, sections), encoding="utf-8")
    return path
