"""Writing a report's files (JSON, Markdown, HTML, plots, frames) into its folder as one atomic set."""

from __future__ import annotations

import json
from pathlib import Path

from .atomic import write_folder_atomic
from .report import frames_file
from .report_figures import frontier_figures
from .report_html import html
from .report_markdown import markdown
from .report_text import suggested_toml


def write_reports(report: dict, folder: Path, images: dict[str, bytes] | None = None) -> Path:
    """``report.json``, ``report.md``, ``report.html`` (breaking-point plots, the calibration's suggested thresholds)
    into ``folder``, as one set.

    The files are written to a fresh folder beside ``folder`` and swapped in by rename, so a reader never sees
    files of two runs mixed; files there that the report does not write are carried over (hard links). A run
    marked ``interrupted`` never replaces a complete report: it goes to ``<folder>.interrupted`` instead.
    Returns the folder written.
    """
    if report.get("interrupted") and _holds_complete_report(folder):
        folder = folder.with_name(folder.name + ".interrupted")
    pngs, images = frontier_figures(report), images or {}
    files = {f"frontier-{name}.png": png for name, png in pngs.items()}
    files |= {frames_file(key): png for key, png in images.items()}
    files |= {
        "report.json": json.dumps(report, indent=1, allow_nan=True).encode(),
        "report.md": markdown(report).encode(),
        "report.html": html(report, pngs, images).encode(),
    }
    if suggested := suggested_toml(report):
        files["suggested-thresholds.toml"] = suggested.encode()
    write_folder_atomic(folder, files, keep=lambda name: not _is_report_file(name))
    return folder


def _is_report_file(name: str) -> bool:
    return name == "suggested-thresholds.toml" or (
        name.startswith(("report.", "frontier-", "frames-"))
        and name.endswith((".json", ".md", ".html", ".png", ".jpg"))
    )


def _holds_complete_report(folder: Path) -> bool:
    try:
        old = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(old, dict) and not old.get("interrupted")
