"""The figures the commands draw (matplotlib, Agg), in one place: ``simulate``, ``evaluate``, ``report``.

* :func:`plot_indicators`: the four indicators against the sample, stages shaded (Xu et al. 2025,
  Fig. 6);
* :func:`plot_weights`: the CRITIC weight of each indicator per sample (Fig. 9);
* :func:`plot_memberships`: each indicator's membership (paper method) or stage evidence (default
  method) per stage and sample (Fig. 10);
* :func:`plot_stages`: identified against true stage, and the stage probabilities (Fig. 11).

matplotlib is imported inside the functions, so importing this module (the CLI does at start-up)
stays cheap. Not a command: the leading underscore keeps it out of ``lubmon``'s subcommands.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

#: Light stage colours for shading behind data (good lubrication, normal wear, severe wear).
STAGE_COLOURS = {"good_lubrication": "#d8ecd3", "normal_wear": "#fbe7c2", "severe_wear": "#f6cccc"}
#: The web page's stage colours, for lines and markers.
STAGE_LINE_COLOURS = {"good_lubrication": "#1e7b34", "normal_wear": "#c77700", "severe_wear": "#c62828"}
DPI = 110
#: File types the figures can be written as (matplotlib's Agg canvas, chosen by the file's suffix).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def stage_blocks(stages: Sequence[str]) -> list[tuple[int, int, str]]:
    """(first, last, stage) of each run of equal stages, 0-based."""
    blocks: list[tuple[int, int, str]] = []
    for j, s in enumerate(stages):
        if blocks and blocks[-1][2] == s:
            blocks[-1] = (blocks[-1][0], j, s)
        else:
            blocks.append((j, j, s))
    return blocks


def plot_indicators(columns: Mapping[str, Sequence[Any]], path: Path, title: str) -> Path:
    """The four indicators against the sample number, stages shaded (cf. Xu et al. 2025, Fig. 6).

    ``columns`` has ``sample``, ``stage``, ``oft_m`` [m], ``wsr_m`` [m], ``crf_hz`` [Hz] and ``crfa``
    [(m/s^2)^2/Hz].
    """
    plt = _pyplot()
    from matplotlib.patches import Patch

    sample = [float(v) for v in columns["sample"]]
    stages = [str(v) for v in columns["stage"]]
    panels = (
        ("oft_m", 1e6, "OFT [µm]", "(a) oil film thickness"),
        ("wsr_m", 1e6, "WSR [µm]", "(b) wear surface roughness"),
        ("crf_hz", 1.0, "CRF [Hz]", "(c) contact resonance frequency"),
        ("crfa", 1.0, "CRFA [(m/s^2)^2/Hz]", "(d) CRF amplitude"),
    )
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for ax, (col, scale, ylabel, name) in zip(axes.flat, panels, strict=True):
        for first, last, stage in stage_blocks(stages):
            ax.axvspan(sample[first] - 0.5, sample[last] + 0.5, color=STAGE_COLOURS[stage], lw=0)
        values = [float(v) * scale for v in columns[col]]
        ax.plot(sample, values, "o-", ms=3, color="k", lw=0.8)
        if col == "crfa" and min(values) > 0:
            # CRFA spans orders of magnitude (near zero while the film holds, then rising): on a linear
            # axis the whole good-lubrication phase would be a flat line at zero.
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.set_title(name, fontsize=10)
        ax.set_xlim(sample[0] - 0.5, sample[-1] + 0.5)
    for ax in axes[1]:
        ax.set_xlabel("sample")
    handles = [Patch(color=c, label=s.replace("_", " ")) for s, c in STAGE_COLOURS.items()]
    fig.legend(handles=handles, loc="upper center", ncol=3, frameon=False, bbox_to_anchor=(0.5, 0.995))
    fig.suptitle(title, y=0.955, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return _save(fig, path)


def _labels(method: str) -> dict[str, str]:
    return {"oft": "OFT slope" if method == "paper" else "OFT", "wsr": "WSR", "crf": "CRF", "crfa": "CRFA"}


def plot_weights(path: Path, x: Any, weights: Any, method: str) -> Path:
    """The weight of each indicator per sample, ``weights`` (n, 4) (cf. Xu et al. 2025, Fig. 9)."""
    from models.identification import INDICATORS

    plt = _pyplot()
    label = _labels(method)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(x, weights[:, i], "o-", ms=3)
        ax.set_title(f"weight of {label[INDICATORS[i]]}")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("weight [-]")
    for ax in axes[1]:
        ax.set_xlabel("sample")
    fig.suptitle(f"CRITIC weights ({method} method; cf. Xu et al. 2025 Fig. 9)")
    fig.tight_layout()
    return _save(fig, path)


def plot_memberships(path: Path, x: Any, memberships: Any, method: str) -> Path:
    """Each indicator's membership or evidence per stage, ``memberships`` (n, 4, 3) (cf. Fig. 10)."""
    from models.identification import INDICATORS, STAGES

    plt = _pyplot()
    label = _labels(method)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for i, ax in enumerate(axes.flat):
        for k, s in enumerate(STAGES):
            ax.plot(
                x, memberships[:, i, k], "o-", ms=3, color=STAGE_LINE_COLOURS[s], label=s.replace("_", " ")
            )
        kind = "membership" if method == "paper" else "stage evidence"
        ax.set_title(f"{kind} of {label[INDICATORS[i]]}")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel(f"{kind} [-]")
    for ax in axes[1]:
        ax.set_xlabel("sample")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Per-indicator memberships ({method} method; cf. Fig. 10)")
    fig.tight_layout()
    return _save(fig, path)


def plot_stages(path: Path, x: Any, true_stages: Any, result: Any, method: str) -> Path:
    """Identified against true stage (indices, or None), and the probabilities (cf. Fig. 11)."""
    import numpy as np

    from models.identification import STAGES

    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    if true_stages is not None:
        a1.step(x, np.asarray(true_stages) + 1, where="mid", color="k", label="true")
    pred = np.where(result.stage >= 0, result.stage + 1, np.nan)
    a1.plot(x, pred, "o", ms=4, color="tab:red", label="identified")
    a1.set_yticks([1, 2, 3], [s.replace("_", " ") for s in STAGES])
    a1.legend(fontsize=8)
    for k, s in enumerate(STAGES):
        a2.plot(
            x, result.probabilities[:, k], "o-", ms=3, color=STAGE_LINE_COLOURS[s], label=s.replace("_", " ")
        )
    a2.set_ylabel("probability")
    a2.set_xlabel("sample")
    a2.legend(fontsize=8)
    fig.suptitle(f"Identified stages ({method} method; cf. Fig. 11)")
    fig.tight_layout()
    return _save(fig, path)


def write_identification_plots(directory: Path, table: Any, result: Any, method: str) -> list[Path]:
    """``weights.png``, ``memberships.png`` and ``stages.png`` (Figs. 9-11) of one assessed table."""
    import numpy as np

    x = np.asarray(table.samples)
    return [
        plot_weights(directory / "weights.png", x, result.weights, method),
        plot_memberships(directory / "memberships.png", x, result.memberships, method),
        plot_stages(directory / "stages.png", x, table.stages, result, method),
    ]
