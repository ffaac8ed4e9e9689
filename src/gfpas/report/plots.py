"""Line plots of MLflow metric histories (PNG, headless); the histories come from
:func:`gfpas.report.runs.metric_history`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # no display on servers and CI
import matplotlib.pyplot as plt

# A line: (x, y), or (x, y, sd) for a mean over seeds, drawn with a band of ± sd around it.
Series = tuple[Sequence[float], ...]


def line_plot(
    panels: Sequence[tuple[str, Mapping[str, Series]]],
    xlabel: str,
    path: Path,
    title: str = "",
) -> Path:
    """One panel per (y label, {line label: (x, y) or (x, y, sd)}), side by side, written to
    `path`."""
    figure, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for axis, (ylabel, series) in zip(axes[0], panels, strict=True):
        for label, (x, y, *sd) in series.items():
            (line,) = axis.plot(x, y, label=label, linewidth=1.2, marker=".", markersize=4)
            if sd:
                mean, half = np.asarray(y, dtype=float), np.asarray(sd[0], dtype=float)
                axis.fill_between(
                    x, mean - half, mean + half, color=line.get_color(), alpha=0.2, linewidth=0
                )
        axis.set_xlabel(xlabel)
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3)
        if series:
            axis.legend(fontsize=7)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
