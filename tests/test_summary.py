"""One summary, four renderings: `queries summary`'s text, markdown and JSON, and the report's
headline table show the same figures, field by field (`queries.summary`)."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

from conftest import run_cli

from lake.catalog import connect
from queries.summary import FIGURE_HEADER, Figure, summarise
from viz.report.context import Context
from viz.report.headline import headline_html


def _cells(line: str) -> list[str]:
    """The cells of a row of `queries summary`'s text table (two spaces or more between)."""
    return re.split(r" {2,}", line.strip())


def test_text_markdown_json_and_report_show_the_same_figures(smoke_lake: Path) -> None:
    lake = ["--lake", str(smoke_lake), "--run", "smoke"]
    with connect(smoke_lake) as con:
        summary = summarise(con, "smoke", window="equilibrium")
        _, page = headline_html(Context(con, "smoke"))
    assert summary.figures and all(isinstance(f, Figure) for f in summary.figures)
    fields = [
        tuple(getattr(f, name) for name in Figure.__dataclass_fields__) for f in summary.figures
    ]
    # JSON: the figures as shown, beside the raw values they come from
    shown = json.loads(run_cli("queries", "summary", *lake, "--json").stdout)
    assert [tuple(f[k] for k in Figure.__dataclass_fields__) for f in shown["figures"]] == fields
    assert shown["pareto"] == json.loads(json.dumps(summary.headline["pareto"]))
    # text: one table row per figure, its five fields in order (empty ones drop out)
    text = run_cli("queries", "summary", *lake).stdout.splitlines()
    at = text.index(next(line for line in text if _cells(line) == list(FIGURE_HEADER)))
    rows = [_cells(line) for line in text[at + 2 : at + 2 + len(fields)]]
    assert rows == [[c.strip() for c in f if c.strip()] for f in fields]
    # markdown: the same rows, `|` escaped
    markdown = run_cli("queries", "summary", *lake, "--markdown").stdout
    for f in fields:
        assert "| " + " | ".join(c.replace("|", "\\|") for c in f) + " |" in markdown, f
    # the report's headline table: the same rows, cell for cell
    table = page[page.index("<table class='headline'>") :]
    table = table[: table.index("</table>")]
    body = re.findall(r"<tr>(.*?)</tr>", table[table.index("<tbody>") :])
    cells = [[html.unescape(c) for c in re.findall(r"<td>(.*?)</td>", row)] for row in body]
    assert cells == [list(f) for f in fields]
    head = re.findall(r"<th>(.*?)</th>", table)
    assert head == list(FIGURE_HEADER)
