"""``lubmon report``: the paper's figures and a short HTML summary for one calibration and one data set.

It scores the data exactly as ``lubmon evaluate`` does (the same functions), then writes to ``--out``:

* ``indicators.png``: the four indicators against the sample with the true stages shaded (cf. Xu et
  al. 2025, Fig. 6);
* ``weights.png``, ``memberships.png``, ``stages.png``: Figs. 9, 10 and 11;
* ``summary.json``: what ``lubmon evaluate --json`` prints, plus the calibration's provenance and the
  file names;
* ``report.html``: accuracy, confusion matrix, the calibration's provenance and the figures, linked by
  relative paths, so the directory can be moved or archived whole. It loads nothing from anywhere else.
"""

from __future__ import annotations

import argparse
import html
import json
import sys
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from service.cli._files import check_output_dir
from service.cli.evaluate import add_data_options, evaluate_args, score_report

FIGURES = (
    (
        "indicators.png",
        "Indicators",
        "The four indicators against the sample, true stages shaded (cf. Fig. 6).",
    ),
    ("weights.png", "Weights", "CRITIC weight of each indicator per sample (cf. Fig. 9)."),
    ("memberships.png", "Memberships", "Membership or stage evidence of each indicator (cf. Fig. 10)."),
    ("stages.png", "Stages", "Identified against true stage, and the stage probabilities (cf. Fig. 11)."),
)
STYLE = """
body { font-family: system-ui, "DejaVu Sans", Arial, sans-serif; max-width: 62rem; margin: 2rem auto;
  padding: 0 1rem; color: #1a1a1a; line-height: 1.45; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.15rem; margin-top: 1.8rem; }
table { border-collapse: collapse; margin: 0.5rem 0; }
th, td { border: 1px solid #d1d5db; padding: 0.25rem 0.6rem; text-align: right; }
th { background: #f3f4f6; } td.key, th.key { text-align: left; }
td.diag { background: #dcfce7; font-weight: 600; }
code { font-family: "DejaVu Sans Mono", monospace; font-size: 0.9em; }
.big { font-size: 1.3rem; } figure { margin: 1rem 0; } img { max-width: 100%; height: auto; }
figcaption { color: #4b5563; font-size: 0.92rem; }
""".strip()


def _percent(value: float | None) -> str:
    """An accuracy as ``lubmon evaluate`` prints it (one decimal), or n/a."""
    return "n/a" if value is None else f"{100 * value:.1f} %"


def _cell(value: Any) -> str:
    if isinstance(value, Mapping | list | tuple):
        return f"<code>{html.escape(json.dumps(value, sort_keys=True))}</code>"
    return html.escape(str(value))


def _key_values(rows: Mapping[str, Any]) -> str:
    body = "".join(
        f'<tr><td class="key">{html.escape(str(k))}</td><td class="key">{_cell(v)}</td></tr>'
        for k, v in rows.items()
    )
    return f"<table>{body}</table>"


def render_html(summary: Mapping[str, Any]) -> str:
    """The report page of a summary (see :func:`build_summary`); self-contained but for the PNG files."""
    from models.identification import STAGES

    e = html.escape
    names = [s.replace("_", " ") for s in STAGES]
    confusion = summary["confusion"]
    head = "".join(f"<th>{e(n)}</th>" for n in names)
    rows = "".join(
        f'<tr><th class="key">{e(names[i])}</th>'
        + "".join(
            f'<td class="{"diag" if i == j else ""}">{count}</td>' for j, count in enumerate(confusion[i])
        )
        + "</tr>"
        for i in range(len(STAGES))
    )
    statuses = ", ".join(f"{e(k)} {v}" for k, v in sorted(summary["status_counts"].items()))
    accuracy = summary["accuracy"]
    errors = summary["errors"]
    error_text = (
        f"Misidentified samples: {e(', '.join(map(str, errors)))} (at most {summary['max_error_distance']} "
        "samples from a stage boundary)."
        if errors
        else "No scored sample was misidentified."
    )
    figures = "".join(
        f'<figure><img src="{e(name)}" alt="{e(title)}: {e(caption)}">'
        f"<figcaption><strong>{e(title)}.</strong> {e(caption)}</figcaption></figure>"
        for name, title, caption in FIGURES
    )
    cal = summary["calibration"]
    return f"""<!doctype html>
<html lang="en">
<head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>lubmon report: {e(summary["data"])}</title>
<style>{STYLE}</style></head>
<body>
<h1>lubmon report: <code>{e(summary["data"])}</code></h1>
<p>{summary["n"]} samples, identified with the <strong>{e(summary["method"])}</strong> method and the
calibration <code>{e(cal["name"])}</code>
(fingerprint <code>{e(summary["calibration_id"][:16])}</code>&hellip;).
Written by lubmon {e(summary["lubmon_version"])} on {e(summary["created_at"])}.</p>

<h2>Accuracy</h2>
<p class="big">Accuracy <strong id="accuracy" data-value="{accuracy!r}">{_percent(accuracy)}</strong>:
<span id="correct">{summary["correct"]}</span> of <span id="scored">{summary["scored"]}</span> scored samples
identified as their true stage.</p>
<p>Only samples whose status is ok are scored; statuses: {statuses}. {error_text}</p>
<table id="confusion"><caption>Confusion matrix: rows true stage, columns identified stage</caption>
<tr><th class="key">true \\ identified</th>{head}</tr>{rows}</table>

<h2>Calibration</h2>
<p>Calibration <code>{e(cal["name"])}</code>, schema version {cal["schema_version"]}. Its provenance, as
recorded when it was built:</p>
{_key_values(cal["provenance"])}
<p>Feature settings it was calibrated with:</p>
{_key_values(cal["feature_settings"])}

<h2>Figures</h2>
{figures}
<p>Same numbers as <code>lubmon evaluate --json</code> (summary.json). Stages and method: Xu et al.,
Lubricants 2025, 13, 383.</p>
</body>
</html>
"""


def build_summary(args: argparse.Namespace, cal: Any, table: Any, sc: Any) -> dict[str, Any]:
    """``lubmon evaluate --json``'s report with the calibration's provenance, data name and figures."""
    from service.cli.calibrate import _lubmon_version

    return {
        **score_report(cal, args.method, table, sc),
        "data": Path(args.data).name,
        "calibration": {
            "name": args.calibration if args.calibration == "default" else Path(args.calibration).name,
            "schema_version": cal.schema_version,
            "provenance": dict(cal.provenance),
            "feature_settings": dict(cal.feature_settings),
        },
        "figures": [name for name, _, _ in FIGURES],
        "lubmon_version": _lubmon_version(),
        "created_at": datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z"),
    }


def _handle(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from models.exceptions import ModelInputError
    from models.identification import STAGES
    from service.cli._plots import plot_indicators, write_identification_plots

    out = Path(args.out)
    try:
        check_output_dir(out, "--out")
    except ValueError as exc:
        print(f"lubmon report: {exc}", file=sys.stderr)
        return 2
    # Shown only when the work takes longer than a second (tqdm's delay).
    with tqdm(total=4, desc="lubmon report", unit="step", file=sys.stderr, delay=1.0) as bar:
        try:
            cal, table, result, sc = evaluate_args(args)
            bar.update()
            columns = {
                "sample": list(table.samples),
                "stage": [STAGES[int(k)] for k in table.stages],
                **{
                    name: list(table.indicators[:, i])
                    for i, name in enumerate(("oft_m", "wsr_m", "crf_hz", "crfa"))
                },
            }
            title = f"{Path(args.data).name}: {table.samples.size} samples, true stages shaded"
            plot_indicators(columns, out / "indicators.png", title)
            bar.update()
            write_identification_plots(out, table, result, args.method)
            bar.update()
            summary = build_summary(args, cal, table, sc)
            (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
            (out / "report.html").write_text(render_html(summary), encoding="utf-8")
            bar.update()
        except (ModelInputError, ValueError, OSError) as exc:
            print(f"lubmon report: {exc}", file=sys.stderr)
            return 2
    print(
        f"wrote {out / 'report.html'} with {len(FIGURES)} figures: accuracy {_percent(summary['accuracy'])} "
        f"({sc.correct}/{sc.scored} scored, {sc.n} samples, {args.method} method)"
    )
    return 0


def register(subparsers: Any) -> None:
    """Add the ``report`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "report",
        help="write the paper's figures and an HTML summary for a calibration and labelled data",
        description=(
            "Identify every sample of a labelled CSV (as 'lubmon evaluate' does) and write to --out: "
            "indicators.png (the four indicators with the true stages shaded, cf. Xu et al. 2025 Fig. 6), "
            "weights.png (Fig. 9), memberships.png (Fig. 10), stages.png (identified against true stage "
            "with the probabilities, Fig. 11), summary.json (the 'lubmon evaluate --json' numbers with the "
            "calibration's provenance) and report.html, which shows them all and links the figures by "
            "relative paths."
        ),
    )
    add_data_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="directory to write the report to")
    p.set_defaults(handler=_handle)
