"""The report as one self-contained HTML page (``report.html``): tables, the figure, what the model saw."""

from __future__ import annotations

import base64
import html as html_lib

from .report_figures import FIGURE_CAPTION, figure_png, frontier_figures
from .report_markdown import markdown
from .report_text import HEADER, precision_of, rows


def html(report: dict, frontier_pngs: dict[str, bytes] | None = None, images: dict[str, bytes] | None = None) -> str:
    """A self-contained page: the stage-wise figure, the table, each condition's worst-task window, breaking points."""

    def img(png: bytes, alt: str) -> str:
        kind = "jpeg" if png[:2] == b"\xff\xd8" else "png"  # the frames are JPEG, the figures PNG
        return (
            f"<img alt='{alt}' src='data:image/{kind};base64,{base64.b64encode(png).decode()}' style='max-width:100%'>"
        )

    body = []
    if report["conditions"]:
        table = "".join("<tr>" + "".join(f"<td>{html_lib.escape(c)}</td>" for c in r) + "</tr>" for r in rows(report))
        head = "".join(f"<th>{html_lib.escape(h)}</th>" for h in HEADER)
        body += [
            img(figure_png(report), "stage-wise figure"),
            f"<p>{html_lib.escape(FIGURE_CAPTION)}</p>",
            f"<table><tr>{head}</tr>{table}</table>",
        ]
    if images:
        body.append(
            "<h2>What the model saw</h2><p>Per condition, its worst task's first planning window (the "
            "history the planner consumed at the start state): clean sensing above, degraded below; "
            "<code>t=</code> is the env step each entry shows, <code>*</code> marks a corrupted entry.</p>"
        )
        for key, png in images.items():
            meta = report.get("frames", {}).get(key, {})
            body.append(
                f"<h3>{html_lib.escape(key)}: {html_lib.escape(meta.get('task', ''))} "
                f"({html_lib.escape(meta.get('why', ''))})</h3>" + img(png, f"first window under {key}")
            )
    for name, png in (frontier_pngs if frontier_pngs is not None else frontier_figures(report)).items():
        body.append(f"<h2>Breaking points: {html_lib.escape(name)}</h2>" + img(png, f"breaking points of {name}"))
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>wmrobust report</title><style>"
        f"body{{font-family:sans-serif;margin:2em}}td,th{{padding:3px 8px;border-bottom:1px solid #ddd;"
        f"text-align:left}}pre{{font-size:12px;overflow-x:auto;background:#f6f6f6;padding:1em}}</style></head><body>"
        f"<h1>wmrobust: {html_lib.escape(report['model']['spec'])} on "
        f"{html_lib.escape(report['env'])}</h1><p>{html_lib.escape(report['created'])}, seed {report['seed']}, "
        f"planner {html_lib.escape(str(report['planner']))}, rollouts in {html_lib.escape(precision_of(report))}</p>"
        f"{''.join(body)}"
        f"<pre>{html_lib.escape(markdown(report))}</pre></body></html>"
    )
