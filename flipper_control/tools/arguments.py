"""argparse types for the tools' numeric flags: a bad value is one line and exit 2.

argparse reports an ArgumentTypeError as `<prog>: error: argument --flag: <reason>`;
without these, a negative baud or timeout reached pyserial or select() as a traceback.
"""

import argparse
from collections.abc import Callable
import math

from flipper_control.hardware.serial_link import BAUD_RANGE


def number_in(low: float, high: float, unit: str = '',
              kind: type = float) -> Callable[[str], float]:
    """Return an argparse type taking a finite number in low..high (kind int or float)."""
    what = 'a whole number' if kind is int else 'a number'

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not {what}') from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f'{text} is outside {low:g}..{high:g}'
                                             + (f' {unit}' if unit else ''))
        return value

    return parse


baud_rate = number_in(*BAUD_RANGE, 'baud', int)
