"""Acceptance 4 (issue 8): ``lubmon report`` writes the figures for the default calibration.

The data is a held-out physics run (``lubmon simulate --scenario paper-simulation --seed 1000``; the
shipped calibration comes from seed 0). The report must write four decodable PNGs of the sizes the
figures are drawn at, with the stage colours in them, a summary.json equal to ``lubmon evaluate
--json``, and an HTML page that links every figure by a relative path and states the same accuracy,
counts and confusion matrix.
"""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.cli import main
from service.cli._plots import DPI, STAGE_COLOURS

HELD_OUT_SEED = 1000
#: Each figure's size in inches as drawn (matplotlib writes exactly figsize x dpi without bbox="tight").
FIGURE_INCHES = {
    "indicators.png": (10.0, 6.5),
    "weights.png": (9.0, 6.0),
    "memberships.png": (9.0, 6.0),
    "stages.png": (9.0, 6.0),
}


class Page(HTMLParser):
    """The images, links and element texts by id of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []
        self.by_id: dict[str, dict[str, str]] = {}
        self.text_of: dict[str, str] = {}
        self.rows: list[list[str]] = []
        self._open: list[str] = []
        self._in_confusion = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(a["src"])
        for name in ("href", "src"):
            if name in a and tag != "img":
                self.links.append(a[name])
        if "id" in a:
            self.by_id[a["id"]] = a
            self.text_of[a["id"]] = ""
            self._open.append(a["id"])
            self._in_confusion = self._in_confusion or a["id"] == "confusion"
        if self._in_confusion and tag == "tr":
            self.rows.append([])

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._in_confusion = False
        if tag in ("strong", "span", "table") and self._open:
            self._open.pop()

    def handle_data(self, data: str) -> None:
        for ident in self._open:
            self.text_of[ident] += data
        if self._in_confusion and self.rows and data.strip():
            self.rows[-1].append(data.strip())


@pytest.fixture(scope="module")
def physics_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / f"paper_simulation_seed{HELD_OUT_SEED}.csv"
    assert (
        main(["simulate", "--scenario", "paper-simulation", "--seed", str(HELD_OUT_SEED), "--out", str(out)])
        == 0
    )
    return out


def evaluate_json(capsys: pytest.CaptureFixture[str], data: Path, method: str) -> dict[str, Any]:
    capsys.readouterr()
    argv = ["evaluate", "--calibration", "default", "--data", str(data), "--method", method, "--json"]
    assert main(argv) == 0
    return dict(json.loads(capsys.readouterr().out))


@pytest.mark.parametrize("method", ["default", "paper"])
def test_report_writes_the_figures_and_a_summary_with_the_evaluate_numbers(
    physics_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], method: str
) -> None:
    import matplotlib.image

    out = tmp_path / "report"
    argv = ["report", "--calibration", "default", "--data", str(physics_csv), "--out", str(out)]
    assert main([*argv, "--method", method]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == sorted([*FIGURE_INCHES, "report.html", "summary.json"])

    for name, (width_in, height_in) in FIGURE_INCHES.items():
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        pixels = matplotlib.image.imread(out / name)  # decodes the whole file: CRCs and zlib streams
        assert pixels.shape[:2] == (round(height_in * DPI), round(width_in * DPI))
        assert 10_000 < len(data) < 2_000_000  # a sensible size for a figure of ~1000 x 700 pixels
        rgb = np.round(pixels[..., :3] * 255).astype(int)
        # Measured: empty 2 x 2 axes ink 3.1 % of the pixels, the drawn figures 5.9 % (stages) to 60 %
        # (indicators, shaded): more than 4.5 % means data was drawn, not only axes.
        assert (rgb < 250).any(axis=-1).mean() > 0.045, name
    # Fig. 6: the three stages are shaded in their colours.
    rgb = np.round(matplotlib.image.imread(out / "indicators.png")[..., :3] * 255).astype(int)
    for colour in STAGE_COLOURS.values():
        shade = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
        assert (np.abs(rgb - shade).max(axis=-1) <= 1).mean() > 0.01, colour

    expected = evaluate_json(capsys, physics_csv, method)
    summary = json.loads((out / "summary.json").read_text())
    for field in ("method", "calibration_id", "accuracy", "scored", "correct", "n", "confusion", "errors"):
        assert summary[field] == expected[field], field
    assert summary["calibration"]["name"] == "default"
    assert summary["calibration"]["provenance"]["seed"] == 0  # the shipped calibration: seed 0 physics

    page = Page()
    page.feed((out / "report.html").read_text(encoding="utf-8"))
    assert sorted(page.images) == sorted(FIGURE_INCHES)  # every figure, by a relative path
    assert all((out / src).is_file() for src in page.images)
    assert not [link for link in page.links if "//" in link]  # nothing from another place
    accuracy = expected["accuracy"]
    assert page.by_id["accuracy"]["data-value"] == repr(accuracy)
    assert page.text_of["accuracy"] == f"{100 * accuracy:.1f} %"  # as lubmon evaluate prints it
    assert f"accuracy {100 * accuracy:.1f} %" in printed
    assert int(page.text_of["correct"]) == expected["correct"]
    assert int(page.text_of["scored"]) == expected["scored"]
    header, *rows = page.rows
    assert header[1:] == ["good lubrication", "normal wear", "severe wear"]
    assert [[int(v) for v in row[1:]] for row in rows] == expected["confusion"]
    text = (out / "report.html").read_text()
    assert "paper-simulation" in text  # the calibration's provenance is shown
    # Measured on this held-out run: 53/53 (default) and 51/53 (paper); the bound only guards that the
    # numbers come from a real classification (chance is 1/3), the equalities above are the test.
    assert accuracy > 0.9


def test_report_explains_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.csv"
    assert main(["report", "--calibration", "default", "--data", str(missing), "--out", str(tmp_path)]) == 2
    assert "lubmon report:" in capsys.readouterr().err
    unlabelled = tmp_path / "unlabelled.csv"
    unlabelled.write_text("oft_m,wsr_m,crf_hz,crfa\n1e-6,5e-7,3000,0.001\n")
    assert (
        main(["report", "--calibration", "default", "--data", str(unlabelled), "--out", str(tmp_path)]) == 2
    )
    assert "stage" in capsys.readouterr().err
    assert not (tmp_path / "report.html").exists()
