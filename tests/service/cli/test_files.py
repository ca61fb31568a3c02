"""``service.cli._files``: the checks of the files named on the command line."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from service.cli._files import check_output_dir, check_output_file, read_input_text
from service.cli._plots import PLOT_SUFFIXES


def test_a_new_file_in_new_directories_is_accepted_and_nothing_is_made(tmp_path: Path) -> None:
    check_output_file(tmp_path / "a" / "b" / "s.csv", "--out")
    check_output_dir(tmp_path / "a" / "windows", "--windows")
    check_output_file(tmp_path / "s.png", "--plot", suffixes=PLOT_SUFFIXES)
    assert list(tmp_path.iterdir()) == []  # the write probe is removed


def test_existing_outputs_of_the_right_kind_are_accepted(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text("old\n")
    check_output_file(tmp_path / "s.csv", "--out")
    check_output_dir(tmp_path, "--out")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
def test_a_directory_nobody_can_write_in_is_refused() -> None:
    # even root cannot create files in /proc, so the check tries rather than reading mode bits
    with pytest.raises(ValueError, match=r"^--out /proc/s2.csv: cannot write in /proc"):
        check_output_file(Path("/proc/s2.csv"), "--out")


def test_unsupported_plot_types_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"--plot .*s2.xyz: unsupported file type '.xyz'; use one of .png"):
        check_output_file(tmp_path / "s2.xyz", "--plot", suffixes=PLOT_SUFFIXES)
    with pytest.raises(ValueError, match="unsupported file type '\\(none\\)'"):
        check_output_file(tmp_path / "s2", "--plot", suffixes=PLOT_SUFFIXES)


def test_the_plot_types_are_ones_matplotlib_writes() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    supported = FigureCanvasAgg.get_supported_filetypes()
    assert {suffix.removeprefix(".") for suffix in PLOT_SUFFIXES} <= set(supported)


def test_inputs_are_read_with_a_plain_message(tmp_path: Path) -> None:
    (tmp_path / "ok.json").write_text('{"a": 1}')
    assert read_input_text(tmp_path / "ok.json", "--calibration", "JSON") == '{"a": 1}'
    with pytest.raises(ValueError, match=r"^--calibration .*none.json: no such file$"):
        read_input_text(tmp_path / "none.json", "--calibration", "JSON")
    with pytest.raises(ValueError, match=r"^--calibration .*: is a directory, not a file$"):
        read_input_text(tmp_path, "--calibration", "JSON")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(ValueError, match=r"^--calibration .*bin.json: not a UTF-8 JSON file$"):
        read_input_text(tmp_path / "bin.json", "--calibration", "JSON")
