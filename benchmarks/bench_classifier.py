"""The classifier's update per observation, ms per call, against the vectorised kernels' one-row update.

Run: ``.venv/bin/python benchmarks/bench_classifier.py``. It feeds ``--observations`` (default 3000)
observations to a fresh ``ClassifierState(load_default_calibration(), method)`` for each method and
times ``update``: OFT ~6e-7 m, WSR from 5e-7 m rising to 2e-6 m, CRF ~3300 Hz, CRFA ~0.01, each with
10 % noise; every 300 s, one interval in ten irregular (0-900 s); one observation in 20 misses an
indicator, one in 33 has one far outside the calibration ranges, one in 100 has only CRF and CRFA.

The baseline is the update as it was before the one-row path (models/identification/row_kernels.py):
that revision's streaming.py and assessment.py, read with ``git show`` (``--baseline REV``, default the
parent of the commit that added row_kernels.py) and run against the vectorised kernels, which the
batch computation still uses. Before timing, both are fed the same observations and must give equal
assessments and states (to_dict), bit for bit; then they are timed interleaved, ``--repeats`` rounds
each (default 7), and the best and median ms per update and the baseline / new ratio are printed,
measured in one run. Timings on a shared machine are noisy: compare the ratios. ``--no-baseline``
times the update alone.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from models.identification import ClassifierState, load_default_calibration

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("oft_m", "wsr_m", "crf_hz", "crfa")


def observations(count: int, seed: int = 0) -> list[tuple[float, dict[str, float | None]]]:
    """(timestamp_s, indicators) pairs as the module docstring describes."""
    rng = np.random.default_rng(seed)
    out = []
    t = 0.0
    for j in range(count):
        level = np.array([6e-7, 5e-7 * (1.0 + 3.0 * j / count), 3300.0, 0.01])
        x = level * (1.0 + 0.1 * rng.standard_normal(4))
        r = rng.random()
        if r < 0.05:
            x[rng.integers(4)] = math.nan
        elif r < 0.08:
            x[rng.integers(4)] *= 1e3
        elif r < 0.09:
            x[:2] = math.nan
        t += 300.0 if rng.random() < 0.9 else float(rng.uniform(0.0, 900.0))
        out.append((t, {k: (None if math.isnan(v) else float(v)) for k, v in zip(NAMES, x, strict=True)}))
    return out


def baseline_revision() -> str:
    """The parent of the commit that added models/identification/row_kernels.py."""
    added = subprocess.run(
        ["git", "log", "--diff-filter=A", "--format=%H", "--", "models/identification/row_kernels.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    if not added:
        raise SystemExit("row_kernels.py is not committed yet: give --baseline REV, or --no-baseline")
    return f"{added[-1]}^"


def _module_of(rev: str, path: str, name: str, scratch: Path) -> ModuleType:
    text = subprocess.run(
        ["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    file = scratch / f"{name}.py"
    file.write_text(text)
    spec = importlib.util.spec_from_file_location(name, file)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def load_baseline(rev: str, scratch: Path) -> ModuleType:
    """streaming.py of ``rev`` as a module, with that revision's make_assessment and row_flags; the
    rest (the vectorised kernels, CRITIC, the calibration) is this tree's."""
    assessment = _module_of(rev, "models/identification/assessment.py", "baseline_assessment", scratch)
    streaming = _module_of(rev, "models/identification/streaming.py", "baseline_streaming", scratch)
    streaming.make_assessment = assessment.make_assessment
    streaming.row_flags = assessment.row_flags
    return streaming


def run(state_class: Any, method: str, obs: list[tuple[float, dict[str, float | None]]]) -> float:
    """Seconds per update over a fresh state fed every observation."""
    state = state_class(load_default_calibration(), method)
    start = time.perf_counter()
    for t, kw in obs:
        state.update(t, **kw)
    return (time.perf_counter() - start) / len(obs)


def same_answers(baseline: Any, method: str, obs: list[tuple[float, dict[str, float | None]]]) -> None:
    cal = load_default_calibration()
    old, new = baseline(cal, method), ClassifierState(cal, method)
    for j, (t, kw) in enumerate(obs):
        a, b = old.update(t, **kw).to_dict(), new.update(t, **kw).to_dict()
        assert repr(a) == repr(b), f"{method}: the answers differ at observation {j}: {a} / {b}"
        assert repr(old.to_dict()) == repr(new.to_dict()), f"{method}: the states differ at observation {j}"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--observations", type=int, default=3000, help="observations per run (default 3000)")
    parser.add_argument("--repeats", type=int, default=7, help="timed runs each way and method (default 7)")
    parser.add_argument("--baseline", metavar="REV", help="git revision of the baseline streaming.py")
    parser.add_argument("--no-baseline", action="store_true", help="time the current update alone")
    args = parser.parse_args()
    obs = observations(args.observations)
    run(ClassifierState, "default", obs[:50])  # imports scipy.special (log_ndtr) outside the timing
    with tempfile.TemporaryDirectory() as scratch:
        baseline = None
        if not args.no_baseline:
            rev = args.baseline or baseline_revision()
            baseline = load_baseline(rev, Path(scratch)).ClassifierState
            print(f"baseline: models/identification/streaming.py of {rev}")
        for method in ("default", "paper"):
            times: dict[str, list[float]] = {"new": [], "baseline": []}
            if baseline is not None:
                same_answers(baseline, method, obs)
            for _ in range(args.repeats):
                times["new"].append(run(ClassifierState, method, obs))
                if baseline is not None:
                    times["baseline"].append(run(baseline, method, obs))
            line = f"{method:>7}: update {min(times['new']) * 1e3:.4f} ms best, "
            line += f"{statistics.median(times['new']) * 1e3:.4f} ms median"
            if baseline is not None:
                old_best, old_median = min(times["baseline"]), statistics.median(times["baseline"])
                line += (
                    f"; baseline {old_best * 1e3:.4f} / {old_median * 1e3:.4f} ms; "
                    f"baseline / new {old_best / min(times['new']):.2f} (best), "
                    f"{old_median / statistics.median(times['new']):.2f} (median); answers equal"
                )
            print(line)
    python = sys.version.split()[0]
    print(f"{args.observations} observations per run, {args.repeats} runs each, Python {python}")


if __name__ == "__main__":
    main()
