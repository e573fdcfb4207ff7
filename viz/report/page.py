"""The report's single HTML page: Vega, Vega-Lite and vega-embed inlined, one section a figure.

The page fetches nothing: the JavaScript bundle comes from vl-convert and the chart specs, with
their data inline, sit in a JSON script block. When every chart has been embedded the page
sets `document.body.dataset.rendered` to "done" (or "failed") and keeps what it drew in
`window.ringlakeReport`, so that a headless browser can tell when it has finished.
"""

from __future__ import annotations

import functools
import html
import json
from typing import Any

from viz.sources import Missing

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2rem auto;
       max-width: 1400px; padding: 0 1.5rem; color: #222; }
h1 { margin-bottom: 0.2rem; } h2 { margin-top: 2.5rem; border-bottom: 1px solid #ddd; }
.meta, .note { color: #666; font-size: 0.9rem; }
.caption { max-width: 60rem; }
.missing { background: #fff4e5; border-left: 4px solid #f0a020; padding: 0.6rem 1rem; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border-bottom: 1px solid #e4e4e4; padding: 0.25rem 0.7rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
nav ol { columns: 2; font-size: 0.95rem; }
.chart { margin: 0.5rem 0; }
.policy-line, .pareto-line, .lambda-flag { font-size: 1.05rem; max-width: 75rem; }
td.caveat { text-align: left; color: #b35900; font-style: italic; }
table.headline td:nth-child(2) { max-width: 40rem; text-align: left; }
table.policy td:nth-child(2) { text-align: left; }
"""

LOADER = """
(async () => {
  const specs = JSON.parse(document.getElementById("ringlake-specs").textContent);
  const status = (window.ringlakeReport = { expected: Object.keys(specs), drawn: [], failed: [] });
  const options = {
    renderer: "canvas",
    actions: { export: true, source: false, compiled: false, editor: false },
  };
  await Promise.all(
    Object.entries(specs).map(async ([key, spec]) => {
      const target = document.getElementById("chart-" + key);
      try {
        await vegaEmbed(target, spec, options);
        status.drawn.push(key);
      } catch (error) {
        status.failed.push(key);
        target.textContent = "This figure failed to draw: " + error;
        console.error("figure " + key + ": " + error);
      }
    })
  );
  document.body.dataset.rendered = status.failed.length ? "failed" : "done";
})();
"""


@functools.lru_cache(maxsize=1)
def javascript_bundle() -> str:
    """Vega, Vega-Lite and vega-embed as one script, from vl-convert (no CDN)."""
    import vl_convert

    bundle = vl_convert.javascript_bundle()
    if "</script" in bundle.lower():  # it goes inside a <script> element as it is
        raise ValueError("the vl-convert bundle contains '</script'; it cannot be inlined")
    return bundle


def _json_in_script(value: Any) -> str:
    # "</" cannot appear inside a <script> element; "<\/" is the same JSON string
    return json.dumps(value, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def render(
    title: str,
    policy_html: str,
    meta_html: str,
    headline_html: str,
    sections: list[tuple[str, str, Any]],
    specs: dict[str, dict],
) -> str:
    """The page. `sections`: (key, title, Figure or Missing) in reading order; the policy check
    comes first, under the title, so that a failed training is the first thing read."""
    esc = html.escape
    toc = "".join(
        f"<li><a href='#fig-{key}'>{esc(name)}</a>"
        f"{' (missing)' if isinstance(item, Missing) else ''}</li>"
        for key, name, item in sections
    )
    body = []
    for n, (key, name, item) in enumerate(sections, start=1):
        body.append(f"<section id='fig-{key}'><h2>{n}. {esc(name)}</h2>")
        if isinstance(item, Missing):
            body.append(
                f"<p class='missing'>Not drawn: <code>{esc(item.relation)}</code>: "
                f"{esc(item.why)}.</p>"
            )
        else:
            body.append(f"<p class='caption'>{esc(item.caption)}</p>")
            body.append(f"<div class='chart' id='chart-{key}' data-figure='{key}'></div>")
            body.append(item.table_html)
        body.append("</section>")
    return "\n".join(
        [
            "<!DOCTYPE html>",
            "<html lang='en'><head><meta charset='utf-8'>",
            f"<title>{esc(title)}</title>",
            f"<style>{CSS}</style>",
            f"<script>{javascript_bundle()}</script>",
            "</head><body>",
            f"<h1>{esc(title)}</h1>",
            policy_html,
            meta_html,
            headline_html,
            f"<nav><h2>Figures</h2><ol>{toc}</ol></nav>",
            *body,
            f"<script type='application/json' id='ringlake-specs'>{_json_in_script(specs)}"
            "</script>",
            f"<script>{LOADER}</script>",
            "</body></html>",
            "",
        ]
    )
