"""The signals that stop any of our processes: Ctrl-C, a kill, and a closed terminal.

SIGHUP is what a dropped SSH session sends: it takes the same path as SIGINT and SIGTERM
(park, pulses off, a Swim goal cancelled), never Python's default of dying on the spot.
No imports beyond the standard library: node and tool packages install these first thing.
"""

import signal

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
