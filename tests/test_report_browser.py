"""report.html renders in a real browser: headless Chromium draws the embedded stage-wise figure."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pytest_wmrobust import report_html

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
BLUE, ORANGE = (0x3B, 0x75, 0xAF), (0xD1, 0x80, 0x3A)  # the figure's visual and temporal bars


def test_report_html_renders_its_figure_in_chromium(tmp_path):
    if shutil.which("chromium") is None:
        if os.environ.get("WMROBUST_REQUIRE_BROWSER"):
            pytest.fail("chromium is not installed (.ci/run installs it)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    folder = tmp_path / "report"
    folder.mkdir()
    data = json.loads((ROOT / "docs" / "example-report" / "report.json").read_text())
    (folder / "report.html").write_text(report_html.html(data))
    shot = tmp_path / "shot.png"
    subprocess.run(
        [str(ROOT / "scripts" / "screenshot-report"), str(folder), str(shot)],
        check=True,
        timeout=120,
        env=os.environ | {"HEIGHT": "900"},
    )
    import cv2

    pixels = cv2.imread(str(shot))[:, :, ::-1].reshape(-1, 3).astype(int)

    def share(colour):
        return float(np.mean(np.abs(pixels - np.array(colour)).sum(1) < 12))

    # the figure is an embedded PNG: if the page did not decode and draw it, neither bar colour would be on screen
    assert share(BLUE) > 0.005 and share(ORANGE) > 0.005, (share(BLUE), share(ORANGE))
