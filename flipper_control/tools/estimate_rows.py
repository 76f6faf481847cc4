"""One row per FlipperEstimate (the CSV layout), and the estimate plot drawn from rows.

Shared by the demo (live) and flipper_bag (from a bag).
"""

from pathlib import Path

import numpy as np

from flipper_control.plots import plot_run
from flipper_interfaces_msgs.msg import FlipperEstimate

ESTIMATE_COLUMNS = ('time_s', 'source', 'left_spread_rad', 'right_spread_rad', 'area_m2',
                    'thrust_n', 'drag_n', 'left_servo_rad')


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
    commanded = data[data[:, 1] == FlipperEstimate.SOURCE_COMMANDED]
    measured = data[data[:, 1] == FlipperEstimate.SOURCE_MEASURED]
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
