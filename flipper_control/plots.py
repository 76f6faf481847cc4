"""Time-series plots with the stroke phases shaded: the drawing only.

tools/estimate_rows.py lays out the data it draws.
"""

from pathlib import Path

import numpy as np

from flipper_control.phases import Phase, phase_name

PHASE_COLOURS = {Phase.PUSH: '#f4a582', Phase.GLIDE: '#92c5de', Phase.RECOVER: '#d9d9d9'}


def _shade(axes, time: np.ndarray, phase: np.ndarray) -> None:
    if len(time) < 2:
        return
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(time) - 1]
    labelled = set()
    for start, end in zip(starts, ends):
        colour = PHASE_COLOURS.get(int(phase[start]))
        name = phase_name(int(phase[start]))
        if colour:
            axes.axvspan(time[start], time[end], color=colour, alpha=0.35, lw=0,
                         label=None if name in labelled else name)
            labelled.add(name)


def plot_run(out: Path, time: np.ndarray, phase: np.ndarray, panels: dict[str, dict],
             title: str, name: str = 'run.png') -> Path:
    """One PNG, a panel per entry of panels ({ylabel: {label: values}}), phases shaded."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(panels), 1, figsize=(9, 2.6 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    for axis, (ylabel, series) in zip(axes, panels.items()):
        _shade(axis, time, phase)
        for label, values in series.items():
            axis.plot(values[0], values[1], label=label, lw=1.2)
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
        axis.legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('time (s)')
    axes[0].set_title(title)
    figure.tight_layout()
    path = Path(out) / name
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
