"""Report figures stay readable at the README's width: no strip of panels far wider than high."""

from __future__ import annotations

import imageio.v3 as iio
import pytest

from viapoint.experiments.report import _convergence_figure

#: Width over height of any report figure (a 7-variant sweep's convergence was 8.75 in one row).
MOST_ASPECT = 3.5


@pytest.mark.parametrize("variants", [1, 3, 7, 12])
def test_per_variant_panels_wrap_into_rows(tmp_path, variants):
    names = [f"v{i}" for i in range(variants)]
    result = {"history": [[1, 10.0], [50, 2.0]], "evaluations": 100}
    groups = {("s", name, "bfgs"): [result] for name in names}
    path = _convergence_figure("s", names, ["bfgs"], groups, tmp_path / "convergence.png")
    height, width = iio.imread(path).shape[:2]
    assert width / height <= MOST_ASPECT, (width, height)
    assert width <= 3 * 4.5 * 110 + 1  # at most three panels a row at the figures' resolution


def test_the_committed_report_figures_are_not_strips():
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs"
    figures = [p for folder in ("pareto", "paper-reproduction", "benchmark") for p in (docs / folder).rglob("*.png")]
    assert len(figures) >= 10
    for figure in figures:
        height, width = iio.imread(figure).shape[:2]
        assert width / height <= MOST_ASPECT, figure
