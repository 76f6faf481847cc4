"""Time-series plots of a run (demo or bag): spread, area and thrust with phases shaded."""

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


# One row per FlipperEstimate, shared by the demo (live) and flipper_bag plot (from a bag).
ESTIMATE_COLUMNS = ('time_s', 'source', 'left_spread_rad', 'right_spread_rad', 'area_m2',
                    'thrust_n', 'drag_n', 'left_servo_rad')
SOURCE_COMMANDED, SOURCE_MEASURED = 0, 1   # FlipperEstimate.SOURCE_*


def estimate_row(time_s: float, estimate) -> tuple:
    """Flatten a FlipperEstimate into ESTIMATE_COLUMNS."""
    return (time_s, estimate.source, estimate.left.spread_angle, estimate.right.spread_angle,
            estimate.left.area + estimate.right.area, estimate.total_thrust,
            estimate.total_drag, estimate.left.servo_angle)


def phase_at(times: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """Phase in force at each time: the last (time, phase) change before it (a step)."""
    if not len(phases):
        return np.zeros_like(times)
    index = np.searchsorted(phases[:, 0], times, side='right') - 1
    return np.where(index >= 0, phases[np.maximum(index, 0), 1], 0)


def plot_estimates(out: Path, rows: list[tuple], phases: list[tuple[float, int]],
                   title: str, name: str) -> Path:
    """Spread, area, thrust/drag and commanded vs measured servo angle, phases shaded."""
    data = np.array(rows) if rows else np.zeros((0, len(ESTIMATE_COLUMNS)))
    commanded = data[data[:, 1] == SOURCE_COMMANDED]
    measured = data[data[:, 1] == SOURCE_MEASURED]
    grid = commanded[:, 0]
    steps = np.array(phases) if phases else np.zeros((0, 2))
    panels = {
        'spread (deg)': {'left': (grid, np.degrees(commanded[:, 2])),
                         'right': (grid, np.degrees(commanded[:, 3]))},
        'area (cm^2)': {'both flippers': (grid, commanded[:, 4] * 1e4)},
        'force (N)': {'thrust': (grid, commanded[:, 5]), 'drag': (grid, commanded[:, 6])},
        'left servo (deg)': {'commanded': (grid, np.degrees(commanded[:, 7])),
                             'measured (Get Position)': (measured[:, 0],
                                                         np.degrees(measured[:, 7]))},
    }
    Path(out).mkdir(parents=True, exist_ok=True)
    return plot_run(Path(out), grid, phase_at(grid, steps), panels, title, name)
